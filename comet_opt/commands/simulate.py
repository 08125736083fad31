"""``comet-opt simulate``: run planners in simulated crowds, write a CSV and a report.

Presets: ``quick`` (the default, what ``make run`` runs: the corridor at 10, 30 and 50
pedestrians, every built-in planner, 20 trials per cell, about 3 minutes on 2 cores) and
``table3`` (the paper's full Table III sweep at 10-50 pedestrians, 100 trials per cell, every
built-in planner). Explicit options override a preset's values.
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

#: Every built-in planner: the paper's three on DWA, the MPC, and the same two deviation layers
#: on the time-to-collision sampler (issue 12: CoMet measured on a base planner that does not
#: collide).
ALL_PLANNERS = ["dwa", "dwa-frozone", "dwa-comet", "mpc-comet", "ttc", "ttc-frozone",
                "ttc-comet"]
PRESETS = {
    "quick": {"scenario": "corridor", "peds": [10, 30, 50], "trials": 20,
              "planners": ALL_PLANNERS},
    "table3": {"scenario": "corridor", "peds": [10, 20, 30, 40, 50], "trials": 100,
               "planners": ALL_PLANNERS},
    "smoke": {"scenario": "corridor", "peds": [10, 30], "trials": 2,
              "planners": ["dwa", "dwa-comet", "mpc-comet", "ttc-comet"]},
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
    parser.add_argument("--scenario",
                        choices=["corridor", "open", "reactive", "reactive-sfm", "replay"],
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
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE_OR_FILE",
                        help="import a module or a .py file first (it may call "
                             "register_planner); no PYTHONPATH needed, also with --jobs/Dask")
    parser.add_argument("--planner-option", action="append", default=[],
                        metavar="NAME.KEY=VALUE",
                        help="a planner option, typed by the planner's options (e.g. "
                             "dwa-comet.max_deviation=0.8, dwa.dwa.predict_time=3)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out folder (default: refuse)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the trials already in --out/trials.csv, run the rest")
    parser.add_argument("--replay", action="store_true",
                        help="also write an animation (GIF) of one trial per planner")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    # -- MCAP recordings (issue 14; comet_opt.evaluation.recording) --
    parser.add_argument("--mcap", action="store_true",
                        help="also write the figure trial of each planner as an MCAP recording "
                             "with ROS 2 schemas (OUT/figure_PLANNER.mcap; ros2 bag play, "
                             "Foxglove)")
    parser.add_argument("--mcap-all", action="store_true",
                        help="write every trial as an MCAP recording (OUT/mcap/)")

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
    """Checks made before any work (issue 13): the seed and the folder that will hold
    ``--out`` (created and probed for writing, so that an unwritable ``--out`` fails now, not
    after the sweep; ``--out`` itself is written atomically by :func:`_outputs`)."""
    from comet_opt.core.files import check_output_dir

    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    parent = Path(args.out).parent
    check_output_dir(parent if str(parent) else Path("."), "--out")


def _option_names(cls) -> set[str]:
    import dataclasses

    return {f.name for f in dataclasses.fields(cls)} if cls is not None else set()


def parse_planner_options(items, planners) -> dict[str, dict[str, str]]:
    """``NAME.KEY=VALUE`` items as ``{name: {key: value}}``, each checked against the
    planner's options type now (an unknown planner or key is a one-line error)."""
    from comet_opt.core.errors import InputError
    from comet_opt.planners import planner_options

    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, eq, value = item.partition("=")
        name, dot, opt = key.partition(".")
        if not eq or not dot or not name or not opt:
            raise UsageError(f"--planner-option: expected NAME.KEY=VALUE, got {item!r}")
        if name not in planners:
            raise UsageError(f"--planner-option: {name!r} is not one of the planners run "
                             f"({', '.join(planners)})")
        out.setdefault(name, {})[opt] = value
    for name, opts in out.items():
        cls = planner_options(name)
        if cls is not None:
            try:
                cls.from_mapping(opts, where=name)
            except InputError as exc:
                raise UsageError(f"--planner-option: {exc}") from None
    return out


def _outputs(out: Path, overwrite: bool, resume: bool):
    """The output folder, written atomically (:class:`~comet_opt.core.files.AtomicDir`), so an
    interrupted run (Ctrl-C during the figures) leaves the previous run's outputs as they
    were."""
    from comet_opt.core.files import AtomicDir

    if out.exists() and not (overwrite or resume):
        raise UsageError(f"--out: {out} exists (pass --overwrite to replace it or "
                         "--resume to continue it)")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {out} is not a directory")
    return AtomicDir(out)


def run(args) -> int:
    out = Path(args.out)
    prepared = _prepare(args)                    # every argument checked before any output
    outputs = _outputs(out, args.overwrite, args.resume)
    try:
        rc = _run(args, prepared, outputs.tmp, out if args.resume and out.exists() else None)
        outputs.commit()
    except BaseException:
        outputs.discard()
        raise
    print(f"report: {out / 'report.md'}")
    return rc


def _previous_rows(previous: Path | None, specs) -> list[dict]:
    """Rows of ``previous/trials.csv`` whose trial is in this sweep (``--resume``)."""
    if previous is None or not (previous / "trials.csv").exists():
        return []
    from comet_opt.evaluation.report import read_csv

    wanted = {(s.scenario, s.peds, s.planner, s.seed) for s in specs}
    return [r for r in read_csv(previous / "trials.csv")
            if (r["scenario"], int(r["peds"]), r["planner"], int(r["seed"])) in wanted]


def _prepare(args):
    """The sweep's settings and :class:`EvalConfig`, every argument checked (one-line
    errors naming the option); nothing is written."""
    from comet_opt.evaluation.trials import EvalConfig, import_plugin
    from comet_opt.models.profiles import get_profile
    from comet_opt.planners import available_planners, planner_options

    check_arguments(args)
    s = _settings(args)
    plugins = []
    for plugin in args.plugin:
        try:
            import_plugin(plugin)
        except ImportError as exc:
            raise UsageError(f"--plugin: cannot import {plugin!r} ({exc})") from None
        plugins.append(str(Path(plugin).resolve()) if plugin.endswith(".py") or
                       Path(plugin).is_file() else plugin)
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
    for name, opts in parse_planner_options(args.planner_option, s["planners"]).items():
        options.setdefault(name, {}).update(opts)
    config = EvalConfig(robot=args.robot, options=options,
                        data_dir=data_dir, sequence=args.sequence, plugins=tuple(plugins))
    # -- MCAP recordings: the writer must be there before anything is computed --
    if args.mcap or args.mcap_all:
        from comet_opt.evaluation.recording import require_mcap

        try:
            require_mcap("--mcap-all" if args.mcap_all else "--mcap")
        except ImportError as exc:
            raise UsageError(str(exc)) from None
    return s, config


def _run(args, prepared, out: Path, previous: Path | None) -> int:
    from comet_opt.evaluation.report import (
        plot_metrics,
        plot_trajectories,
        write_animation,
        write_csv,
        write_report,
    )
    from comet_opt.evaluation.trials import (
        TrialSpec,
        build_scenario,
        run_sweep,
        simulate_spec,
        sweep_specs,
    )
    from comet_opt.simulation.scenario import save_scenario

    s, config = prepared
    if args.mcap_all:                    # every trial recorded by its worker, into OUT/mcap
        import dataclasses

        config = dataclasses.replace(config, record_dir=str(out / "mcap"))
    specs = sweep_specs(s["scenario"], s["peds"], s["planners"], s["trials"], args.seed)
    kept = _previous_rows(previous, specs)
    done = {(r["scenario"], int(r["peds"]), r["planner"], int(r["seed"])) for r in kept}
    todo = [sp for sp in specs if (sp.scenario, sp.peds, sp.planner, sp.seed) not in done]

    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="trials", unit="trial", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(1)

    rows, timing = run_sweep(todo, config, jobs=min(args.jobs, max(1, len(todo))),
                             executor=args.executor, scheduler=args.scheduler,
                             progress=progress)
    if bar is not None:
        bar.close()
    if kept:
        rows = sorted(kept + rows, key=lambda r: (r["scenario"], int(r["peds"]), r["planner"],
                                                  int(r["seed"])))
        timing["resumed_trials"] = len(kept)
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
    # -- MCAP recordings of the figure trial, one per planner --
    recordings: list[str] = []
    if args.mcap:
        from comet_opt.evaluation.recording import StepRecorder

        for p in s["planners"]:
            recorder = StepRecorder()
            tr = simulate_spec(TrialSpec(pic_spec.scenario, pic_spec.peds, p, pic_spec.seed),
                               config, record=recorder)
            recordings.append(recorder.write(tr, out / f"figure_{p}.mcap").name)
    command = "comet-opt simulate " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 1 and sys.argv[1] == "simulate" else ""
    notes = (f"Robot profile `{args.robot}`, control period {config.dt} s, CoMet/Frozone "
             f"parameters {config.params} (see docs/evaluation.md), grouping "
             f"`{args.grouping}`. Trajectory picture and animation: crowd size "
             f"{pic_spec.peds}, seed {pic_spec.seed} (scenario saved as "
             f"`figure_scenario.json`).")
    report = write_report(rows, out, s["planners"], sizes, s["scenario"], timing, figures,
                          command, notes)
    jobs = max(1, int(timing["jobs"]))
    print(f"trials: {len(todo)} run ({len(kept)} kept from before) in "
          f"{timing['wall_s']:.1f} s wall ({jobs} job(s), {timing['executor']}; CPU "
          f"{timing['trial_cpu_s']:.1f} s = {timing['trial_cpu_s'] / jobs:.1f} s on {jobs} "
          f"idle core(s)); figures {timing['figures_s']:.1f} s")
    print(f"csv: {args.out}/{csv_path.name}")
    if recordings:
        print(f"mcap: {', '.join(f'{args.out}/{r}' for r in recordings)}")
    if args.mcap_all:
        print(f"mcap: {len(todo)} recordings in {args.out}/mcap")
    del report
    return 0
