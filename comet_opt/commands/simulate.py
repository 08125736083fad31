"""``comet-opt simulate``: run planners in simulated crowds, write a CSV and a report.

Presets: ``quick`` (the default, what ``make run`` runs: the corridor at 10-50 pedestrians,
all four planners, 20 trials per cell, about 2 minutes on 2 cores) and ``table3`` (the paper's
full Table III sweep, 100 trials per cell). Explicit options override a preset's values.
"""

from __future__ import annotations

import os
import shlex
import sys
import time
from pathlib import Path

from . import UsageError

NAME = "simulate"
HELP = "simulate planners in crowds (Table III and beyond): CSV, Markdown report, figures"

PRESETS = {
    "quick": {"scenario": "corridor", "peds": [10, 20, 30, 40, 50], "trials": 20,
              "planners": ["dwa", "dwa-frozone", "dwa-comet", "mpc-comet"]},
    "table3": {"scenario": "corridor", "peds": [10, 20, 30, 40, 50], "trials": 100,
               "planners": ["dwa", "dwa-frozone", "dwa-comet", "mpc-comet"]},
    "smoke": {"scenario": "corridor", "peds": [10, 30], "trials": 2,
              "planners": ["dwa", "dwa-frozone", "dwa-comet", "mpc-comet"]},
}
SCENARIO_SIZES = {"open": [50, 75, 100], "replay": [0]}


def _default_data_dir() -> str:
    env = os.environ.get("COMET_OPT_DATA")
    if env:
        return env
    return str(Path(__file__).resolve().parents[2].parent / "shared" / "data")


def add_arguments(parser) -> None:
    parser.add_argument("--preset", choices=sorted(PRESETS), default="quick",
                        help="named sweep (default quick; table3 = the paper's full sweep)")
    parser.add_argument("--scenario", choices=["corridor", "open", "reactive", "replay"],
                        help="scenario (default from the preset: corridor)")
    parser.add_argument("--peds", type=int, nargs="+", metavar="N",
                        help="crowd sizes (people; groups for 'open'; ignored by 'replay')")
    parser.add_argument("--trials", type=int, help="trials (seeds) per crowd size and planner")
    parser.add_argument("--planners", nargs="+", metavar="NAME",
                        help="planners (dwa dwa-frozone dwa-comet mpc-comet, or registered)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--out", default="out/simulate", help="output directory")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="parallel worker processes (default: all cores)")
    parser.add_argument("--executor", choices=["local", "dask"], default="local",
                        help="local processes or a Dask cluster (LocalCluster by default)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler")
    parser.add_argument("--robot", default="turtlebot2", help="robot profile (default "
                        "turtlebot2, the paper's robot)")
    parser.add_argument("--sequence", default="eth", choices=["eth", "hotel", "zara01"],
                        help="replay sequence")
    parser.add_argument("--data-dir", default=None, help="shared data directory (replay)")
    parser.add_argument("--grouping", choices=["auto", "oracle", "perceived"], default="auto",
                        help="CoMet groups: the scenario's (pre-assigned cohesion; 'auto' "
                             "does so when the scenario has groups) or classified from the "
                             "observed people (SPEC §2-3)")
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                        help="import MODULE first (it may call register_planner)")
    parser.add_argument("--replay", action="store_true",
                        help="also write an animation (GIF) of one trial per planner")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _settings(args) -> dict:
    s = dict(PRESETS[args.preset])
    for key in ("scenario", "peds", "trials", "planners"):
        value = getattr(args, key)
        if value is not None:
            s[key] = value
    if args.scenario is not None and args.peds is None:
        s["peds"] = SCENARIO_SIZES.get(args.scenario, s["peds"])
    if s["trials"] < 1:
        raise UsageError("--trials: must be >= 1")
    if any(n < 0 for n in s["peds"]):
        raise UsageError("--peds: crowd sizes must be >= 0")
    if args.jobs < 1:
        raise UsageError("--jobs: must be >= 1")
    return s


def check_arguments(args) -> None:
    """Checks made before any work (issue 13): the seed and the output folder (created and
    probed for writing, so that an unwritable ``--out`` fails now, not after the sweep)."""
    from comet_opt.core.files import check_output_dir

    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    check_output_dir(args.out, "--out")


def _option_names(cls) -> set[str]:
    import dataclasses

    return {f.name for f in dataclasses.fields(cls)} if cls is not None else set()


def run(args) -> int:
    import importlib

    from comet_opt.evaluation.report import (
        plot_metrics,
        plot_trajectories,
        write_animation,
        write_csv,
        write_report,
    )
    from comet_opt.evaluation.trials import (
        EvalConfig,
        TrialSpec,
        build_scenario,
        run_sweep,
        simulate_spec,
        sweep_specs,
    )
    from comet_opt.models.profiles import get_profile
    from comet_opt.planners import available_planners, planner_options
    from comet_opt.simulation.scenario import save_scenario

    check_arguments(args)
    s = _settings(args)
    for mod in args.plugin:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise UsageError(f"--plugin: cannot import {mod!r} ({exc})") from None
    known = available_planners()
    for p in s["planners"]:
        if p not in known:
            raise UsageError(f"--planners: unknown planner {p!r}; available: "
                             f"{', '.join(known)}")
    try:
        get_profile(args.robot)
    except KeyError as exc:
        raise UsageError(f"--robot: {exc.args[0]}") from None
    data_dir = args.data_dir or _default_data_dir()
    if s["scenario"] == "replay" and not Path(data_dir).is_dir():
        raise UsageError(f"--data-dir: {data_dir} is not a directory")
    options = {p: {"grouping": args.grouping} for p in s["planners"]
               if "grouping" in _option_names(planner_options(p))}
    config = EvalConfig(robot=args.robot, options=options,
                        data_dir=data_dir, sequence=args.sequence, plugins=tuple(args.plugin))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    specs = sweep_specs(s["scenario"], s["peds"], s["planners"], s["trials"], args.seed)

    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), desc="trials", unit="trial", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(1)

    rows, timing = run_sweep(specs, config, jobs=min(args.jobs, max(1, len(specs))),
                             executor=args.executor, scheduler=args.scheduler,
                             progress=progress)
    if bar is not None:
        bar.close()
    csv_path = write_csv(rows, out / "trials.csv")
    figures: list[str] = []
    sizes = s["peds"]
    t_fig = time.perf_counter()
    pic_spec = TrialSpec(s["scenario"], max(s["peds"]), s["planners"][0], args.seed)
    scenario = build_scenario(pic_spec, config)
    save_scenario(scenario, out / "figure_scenario.json")
    if not args.no_figures:
        if len(sizes) > 1:
            figures.append(plot_metrics(rows, s["planners"], sizes, out / "metrics.png",
                                        s["scenario"]).name)
        trs = [simulate_spec(TrialSpec(pic_spec.scenario, pic_spec.peds, p, pic_spec.seed),
                             config) for p in s["planners"]]
        figures.append(plot_trajectories(trs, out / "trajectories.png").name)
        if args.replay:
            figures.append(write_animation(trs, out / "replay.gif").name)
    elif args.replay:
        trs = [simulate_spec(TrialSpec(pic_spec.scenario, pic_spec.peds, p, pic_spec.seed),
                             config) for p in s["planners"]]
        figures.append(write_animation(trs, out / "replay.gif").name)
    timing["figures_s"] = time.perf_counter() - t_fig
    command = "comet-opt simulate " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 1 and sys.argv[1] == "simulate" else ""
    notes = (f"Robot profile `{args.robot}`, control period {config.dt} s, CoMet/Frozone "
             f"parameters {config.params} (see docs/evaluation.md), grouping "
             f"`{args.grouping}`. Trajectory picture and animation: crowd size "
             f"{pic_spec.peds}, seed {pic_spec.seed} (scenario saved as "
             f"`figure_scenario.json`).")
    report = write_report(rows, out, s["planners"], sizes, s["scenario"], timing, figures,
                          command, notes)
    print(f"trials: {len(rows)} in {timing['wall_s']:.1f} s wall "
          f"({timing['jobs']} job(s), {timing['executor']}; CPU {timing['trial_cpu_s']:.1f} s "
          f"= {timing['trial_cpu_s'] / 2:.1f} s on 2 idle cores); figures "
          f"{timing['figures_s']:.1f} s")
    print(f"csv: {csv_path}")
    print(f"report: {report}")
    return 0
