"""Cost of the simulation's parts: one control tick of every planner, one trial.

    python benchmarks/bench_simulation.py            # short (~20 s)
    python benchmarks/bench_simulation.py --long     # more repetitions and crowd sizes
    python benchmarks/bench_simulation.py --json     # rows as JSON

Prints per-call medians measured side by side in one run (a control tick of each planner at
10-50 people: issue 12's target is <= 5 ms median for ``ttc`` at 50), and the CPU time of a
corridor trial per planner, from which the full Table III sweep's cost on 2 idle cores
follows; writes the rows to ``--out`` (JSON). With ``--kernels both`` (the default when numba
is installed) every row is measured with the planners' compiled kernels and with their numpy
reference (``COMET_OPT_KERNELS=numpy``) in turn, and the ratio of the two sweep estimates is
printed: the kernels return the same bits, so the trials are the same trials.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

from comet_opt.core.params import CometParams
from comet_opt.core.planning import Observation
from comet_opt.core.types import Person, RobotState
from comet_opt.evaluation.trials import EvalConfig, TrialSpec, run_trial_spec
from comet_opt.models.profiles import get_profile
from comet_opt.planners import PlannerContext, kernels, make_planner
from comet_opt.planners.dwa import DWAConfig, dwa_control
from comet_opt.simulation import corridor, scenario_groups
from comet_opt.simulation.crowd import linear_state


def _observation(peds: int) -> Observation:
    sc = corridor(peds, 0)
    P, V = linear_state(sc.crowd, 5.0)
    people = tuple(Person(int(i), P[k], V[k]) for k, i in enumerate(sc.crowd.ids)
                   if abs(P[k, 0] - 4.0) < 7.0)
    robot = RobotState([4.0, 0.0], 0.0, [0.6, 0.0], sc.goal)
    return Observation.of(5.0, robot, 0.0, people, scenario_groups(sc), sc.walls, 0.2)


def _median_us(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(ts)


PLANNERS = ("dwa", "dwa-frozone", "dwa-comet", "mpc-comet", "ttc", "ttc-frozone", "ttc-comet")


@contextmanager
def _kernels(mode: str):
    """Run the planners' ``compiled`` kernels or their ``numpy`` reference."""
    old = os.environ.get("COMET_OPT_KERNELS")
    os.environ["COMET_OPT_KERNELS"] = mode
    try:
        yield
    finally:
        if old is None:
            del os.environ["COMET_OPT_KERNELS"]
        else:
            os.environ["COMET_OPT_KERNELS"] = old


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--long", action="store_true")
    ap.add_argument("--out", default="out/bench_simulation.json",
                    help="where the rows are written (JSON)")
    ap.add_argument("--kernels", choices=("both", "compiled", "numpy"), default=None,
                    help="the planners' kernels to measure (default: both when numba is "
                         "installed, else numpy)")
    args = ap.parse_args()
    have = kernels.compiled() is not None            # loads (or compiles) them once, first
    modes = {"both": ("compiled", "numpy"), "compiled": ("compiled",), "numpy": ("numpy",),
             None: ("compiled", "numpy") if have else ("numpy",)}[args.kernels]
    if "compiled" in modes and not have:
        ap.error("--kernels: the compiled kernels need numba (pip install comet-opt[fast])")
    tag = (lambda m: f" [{m}]") if len(modes) > 1 else (lambda m: "")
    reps = 300 if args.long else 60
    limits = get_profile("turtlebot2")
    ctx = PlannerContext(limits, 0.2, CometParams(t_h=3.0, constraint="path"))
    rows = []
    for peds in ((10, 30, 50) if not args.long else (10, 20, 30, 40, 50)):
        obs = _observation(peds)
        rows.append({"what": "dwa_control", "peds": peds, "seen": len(obs.people),
                     "median_us": _median_us(lambda o=obs: dwa_control(o, limits, DWAConfig()),
                                             reps)})
        for name in PLANNERS:       # one control tick of each planner, side by side
            for mode in modes:
                with _kernels(mode):
                    pl = make_planner(name, ctx)
                    rows.append({"what": f"{name} step{tag(mode)}", "peds": peds,
                                 "seen": len(obs.people), "kernels": mode,
                                 "median_us": _median_us(lambda p=pl, o=obs: p.step(o), reps)})
    trials = 6 if args.long else 2
    cfg = EvalConfig()
    sizes = (10, 30, 50)
    for name in PLANNERS:
        for peds in sizes:
            ts = {m: [] for m in modes}
            for s in range(trials):
                for mode in modes:              # the same trial with each, in turn
                    with _kernels(mode):
                        c0 = time.process_time()
                        run_trial_spec(TrialSpec("corridor", peds, name, s), cfg)
                        ts[mode].append(time.process_time() - c0)
            for mode in modes:
                rows.append({"what": f"{name} trial (CPU){tag(mode)}", "peds": peds,
                             "seen": None, "kernels": mode,
                             "median_us": 1e6 * statistics.median(ts[mode])})
    # the Table III sweep: 7 planners x 10-50 people x 100 seeds; the sizes between the
    # measured ones interpolated linearly
    per = {(r["what"], r["peds"]): r["median_us"] / 1e6 for r in rows if "trial" in r["what"]}
    est = {}
    for mode in modes:
        est[mode] = 0.0
        for name in PLANNERS:
            t10, t30, t50 = (per[(f"{name} trial (CPU){tag(mode)}", n)] for n in sizes)
            est[mode] += 100 * (t10 + (t10 + t30) / 2 + t30 + (t30 + t50) / 2 + t50)
        rows.append({"what": f"Table III sweep on 2 idle cores (s, estimate){tag(mode)}",
                     "peds": 0, "seen": None, "kernels": mode,
                     "median_us": 1e6 * est[mode] / 2})
    if len(modes) > 1:
        rows.append({"what": "sweep estimate, compiled / numpy", "peds": 0, "seen": None,
                     "kernels": "both", "ratio": est["compiled"] / est["numpy"]})
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")
    if args.json:
        print(json.dumps(rows))
        return
    print(f"{'what':58s} {'peds':>5s} {'seen':>5s} {'median':>12s}")
    for r in rows:
        if "ratio" in r:
            print(f"{r['what']:58s} {'':5s} {'':5s} {r['ratio']:10.2f} x")
            continue
        v = r["median_us"]
        txt = f"{v:9.0f} us" if v < 1e5 else f"{v / 1e6:9.2f} s "
        print(f"{r['what']:58s} {r['peds']:5d} {str(r['seen'] or ''):>5s} {txt:>12s}")
    print(f"rows written to {out}")


if __name__ == "__main__":
    main()
