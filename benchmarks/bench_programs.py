"""Deviation programs vs the exact solver: time and agreement for 1, 3 and 10 zones.

    python benchmarks/bench_programs.py            # 30 problems per zone count
    python benchmarks/bench_programs.py --n 200    # longer run
    python benchmarks/bench_programs.py --json     # JSON list of rows

Every row is measured in the same run on the same problems (random_cases with zones near the
circle, both constraint modes). ``ratio`` = median time / exact median time. The qp-* rows are
the half-space QP variant, graded as a relaxation (docs/programs.md). ``qp-daqp[goal]`` is the
one-QP heuristic selection.
"""

from __future__ import annotations

import argparse
import json

from comet_opt.bench.agreement import cross_check, random_cases
from comet_opt.solvers import available_solvers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30, help="problems per zone count")
    ap.add_argument("--zones", type=int, nargs="+", default=[1, 3, 10])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", nargs="+")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    solvers = args.solvers or [s for s in available_solvers() if s != "exact"]
    rows = []
    for nz in args.zones:
        cases = random_cases(args.n, seed=args.seed + nz, n_zones=nz)
        names = list(solvers)
        cc = cross_check(cases, names)
        extra = cross_check(cases, ["qp-daqp"], settings={"qp-daqp": {"selection": "goal"}})
        for s in extra.summaries:
            s.solver = "qp-daqp[goal]"
        for s in cc.summaries + extra.summaries:
            rows.append({"zones": nz, "solver": s.solver, "n": s.n,
                         "median_ms": 1e3 * s.median_time, "p90_ms": 1e3 * s.p90_time,
                         "exact_median_ms": 1e3 * s.exact_median_time,
                         "ratio": s.time_ratio, "agreement": s.agreement_rate,
                         "failures": s.failures, "refuted": s.refuted,
                         "interior": s.interior, "variant": s.variant})
    if args.json:
        print(json.dumps(rows))
        return
    print(f"{'zones':>5} {'solver':<16}{'median ms':>10}{'p90 ms':>9}{'ratio':>8}"
          f"{'agree':>7}{'fail':>5}{'refut':>6}{'inter':>6}")
    for r in rows:
        print(f"{r['zones']:>5} {r['solver'] + (' *' if r['variant'] else ''):<16}"
              f"{r['median_ms']:>10.3f}{r['p90_ms']:>9.3f}{r['ratio']:>8.1f}"
              f"{r['agreement']:>7.2f}{r['failures']:>5}{r['refuted']:>6}{r['interior']:>6}")
    print("exact median ms per zone count: "
          + ", ".join(f"{r['zones']}: {r['exact_median_ms']:.3f}" for r in rows
                      if r["solver"] == solvers[0]))


if __name__ == "__main__":
    main()
