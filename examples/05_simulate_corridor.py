"""A small corridor evaluation: the four planners on the same seeded crowds (SPEC §7 metrics).

    python examples/05_simulate_corridor.py

For the full Table III sweep use ``comet-opt simulate --preset table3 --out DIR``.
"""

from collections import defaultdict
from statistics import fmean

from comet_opt.evaluation import EvalConfig, run_sweep, sweep_specs

PLANNERS = ["dwa", "dwa-frozone", "dwa-comet", "mpc-comet"]
specs = sweep_specs("corridor", sizes=[20], planners=PLANNERS, trials=3, seed=0)
rows, timing = run_sweep(specs, EvalConfig())
cells = defaultdict(list)
for row in rows:
    cells[row["planner"]].append(row)
print(f"corridor, 20 pedestrians, {len(specs) // len(PLANNERS)} seeds per planner "
      f"({timing})")
print(f"{'planner':<13}{'success':>8}{'frozen':>8}{'deviation (deg)':>17}{'path length':>13}")
for name in PLANNERS:
    m = {k: fmean(float(r[k]) for r in cells[name])
         for k in ("success", "frozen", "avg_deviation_deg", "path_length_norm")}
    print(f"{name:<13}{m['success']:>8.2f}{m['frozen']:>8.2f}"
          f"{m['avg_deviation_deg']:>17.1f}{m['path_length_norm']:>13.2f}")
