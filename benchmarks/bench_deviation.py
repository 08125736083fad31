"""Speed of the exact deviation solver against a brute-force angle grid, and the batched solver.

Prints median and p90 microseconds per solve for 1, 5, 10, 20 and 50 zones in both constraint
modes, measured side by side in one run, and the batched entry point's throughput. Zones are
inflated random crowds' PFZs (octagon-inflated hulls of 1-4 people, so 8-12 edges each) in
front of a robot at 1 m/s with t_h = 2 s. ``not free`` is the share of problems whose current
trajectory is blocked; ``exact-blocked`` times the exact solver on those alone (mode free is
decided by one point test and returns early).

    python benchmarks/bench_deviation.py [--json] [--out FILE.json] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from comet_opt import CometParams
from comet_opt.method.freezing_zone import inflate
from comet_opt.solvers import DeviationProblem
from comet_opt.solvers.batched import pack_batch, solve_batch
from comet_opt.solvers.exact import blocked_mask, solve

GRID = 3600          # brute-force reference: 0.1 deg steps
GRID_PHI = np.linspace(-math.pi, math.pi, GRID, endpoint=False)


def crowd_problem(rng, n_zones, constraint):
    params = CometParams()
    zones = []
    for _ in range(n_zones):
        ctr = rng.uniform([0.5, -3], [5, 3])
        pts = ctr + rng.normal(0, 0.4, (int(rng.integers(1, 5)), 2))
        zones.append(inflate(pts, params, float(rng.uniform(1, 8))))
    return DeviationProblem([0, 0], [1.0, 0.0], [10, rng.uniform(-2, 2)], 2.0, tuple(zones),
                            constraint)


def brute_force(problem, grid=GRID_PHI):
    """Avoid mode on a fine grid (the reference a user would write first)."""
    blocked = blocked_mask(problem, grid).any(axis=0)
    if not blocked[GRID // 2]:
        return 0.0
    free = np.flatnonzero(~blocked)
    if free.size == 0:
        return None
    return float(grid[free[np.argmin(problem.objective(grid[free]))]])


def time_each(fn, problems, repeats):
    ts = []
    for _ in range(repeats):
        for p in problems:
            t = time.perf_counter()
            fn(p)
            ts.append(time.perf_counter() - t)
    ts = np.array(ts) * 1e6
    return float(np.median(ts)), float(np.percentile(ts, 90))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ap.add_argument("--out", help="also write the rows to this JSON file")
    ap.add_argument("--problems", type=int, default=200, help="problems per configuration")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", type=int, default=20000, help="problems per batched run")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    for constraint in ("endpoint", "path"):
        for nz in (1, 5, 10, 20, 50):
            probs = [crowd_problem(rng, nz, constraint) for _ in range(args.problems)]
            modes = [solve(p).mode for p in probs]   # also packs the half-spaces once
            blocked = [p for p, m in zip(probs, modes, strict=True) if m != "free"]
            share = round(len(blocked) / len(probs), 2)
            for name, fn in (("exact", solve), ("grid-3600", brute_force)):
                med, p90 = time_each(fn, probs, args.repeats)
                rows.append({"zones": nz, "constraint": constraint, "solver": name,
                             "median_us": round(med, 2), "p90_us": round(p90, 2),
                             "blocked_share": share})
            if blocked:   # the problems that need the full solve (not mode free)
                med, p90 = time_each(solve, blocked, args.repeats)
                rows.append({"zones": nz, "constraint": constraint, "solver": "exact-blocked",
                             "median_us": round(med, 2), "p90_us": round(p90, 2),
                             "blocked_share": 1.0})
            # batched throughput
            n_b = args.batch if nz <= 10 else args.batch // 10
            reps = [probs[i % len(probs)] for i in range(n_b)]
            t0 = time.perf_counter()
            chunk = 1024 if nz <= 5 else 256
            packed = [pack_batch(reps[i:i + chunk]) for i in range(0, n_b, chunk)]
            t_pack = time.perf_counter() - t0
            t0 = time.perf_counter()
            for pb in packed:
                solve_batch(pb)
            dt = time.perf_counter() - t0
            rows.append({"zones": nz, "constraint": constraint, "solver": "batched",
                         "median_us": round(dt / n_b * 1e6, 3), "p90_us": None,
                         "problems_per_s": round(n_b / dt), "pack_s": round(t_pack, 3),
                         "blocked_share": share})
    meta = {"python": sys.version.split()[0], "numpy": np.__version__,
            "machine": platform.machine(), "processor": platform.processor()}
    if args.out:
        Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"exact deviation solver vs a {GRID}-angle grid (us per solve; {meta})")
    print(f"{'constraint':<10}{'zones':>6}  {'solver':<14}{'median':>10}{'p90':>10}"
          f"{'ratio':>8}{'problems/s':>12}{'not free':>10}")
    base = {(r["constraint"], r["zones"]): r["median_us"] for r in rows if r["solver"] == "exact"}
    for r in rows:
        ratio = r["median_us"] / base[(r["constraint"], r["zones"])]
        p90 = "" if r["p90_us"] is None else f"{r['p90_us']:.1f}"
        pps = r.get("problems_per_s", "")
        print(f"{r['constraint']:<10}{r['zones']:>6}  {r['solver']:<14}{r['median_us']:>10.2f}"
              f"{p90:>10}{ratio:>8.2f}{pps:>12}{r['blocked_share']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
