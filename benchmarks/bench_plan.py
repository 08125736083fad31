"""Scaling of ``comet-opt plan`` with the number of people (issue 13 item 7: linear).


For crowds of 1,000 to 10,000 people (clusters of 1-3 walking together or standing, 0.3
people per m^2, the robot in the middle) it prints, measured side by side in one run:

* ``plan`` — :func:`comet_opt.method.scene.plan` plus the JSON of the result (what the
  command does after reading the file), and its cost per person;
* ``classify`` — :func:`comet_opt.method.groups.classify_groups` (clusters per connected
  component of the "within gamma" graph);
* ``dense`` — the reference a user would write first: one ``n x n`` compatibility matrix and
  one complete linkage for everyone (SPEC §2 as stated), up to 3,000 people (its memory grows
  with ``n^2``), with ``same`` saying whether both give the same groups;
* ``cli`` — the whole ``comet-opt plan`` command on the scene file (interpreter start and
  imports included), for the largest crowd the JSON contract accepts (5,000 people,
  ``comet_opt.core.contracts.LIMITS``; the library takes any number).

    python benchmarks/bench_plan.py [--sizes 1000 3000 5000 10000] [--json] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from comet_opt.core.contracts import LIMITS
from comet_opt.core.params import CometParams
from comet_opt.core.types import Person, RobotState
from comet_opt.method.groups import classify_groups, compatibility_distances
from comet_opt.method.scene import plan


def crowd(n: int, seed: int = 0) -> list[Person]:
    """``n`` people in clusters of 1-3 (80 % walking, with small noise), 0.3 per m^2."""
    rng = np.random.default_rng(seed)
    side = float(np.sqrt(n / 0.3))
    people: list[Person] = []
    while len(people) < n:
        c = rng.uniform(-side / 2, side / 2, 2)
        v = rng.normal(0, 0.8, 2) if rng.random() < 0.8 else np.zeros(2)
        for _ in range(min(int(rng.integers(1, 4)), n - len(people))):
            people.append(Person(len(people), c + rng.normal(0, 0.4, 2),
                                 v + rng.normal(0, 0.03, 2)))
    return people


def dense_groups(people: list[Person], params: CometParams) -> list[tuple[int, ...]]:
    """SPEC §2 with one matrix for everyone (the reference)."""
    P = np.array([p.position for p in people])
    V = np.array([p.velocity for p in people])
    D = compatibility_distances(P, V, params)
    D = np.where(np.isfinite(D), D, 10.0 * params.gamma + 1.0)
    labels = fcluster(linkage(squareform(D, checks=False), method="complete"), t=params.gamma,
                      criterion="distance")
    clusters: dict[int, list[int]] = {}
    for p, lab in zip(people, labels, strict=True):
        clusters.setdefault(int(lab), []).append(p.id)
    return sorted((tuple(sorted(c)) for c in clusters.values() if len(c) >= 2),
                  key=lambda g: g[0])


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 5000, 10000])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs, best kept")
    ap.add_argument("--dense-max", type=int, default=3000,
                    help="largest crowd for the dense reference")
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ap.add_argument("--out", help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    params = CometParams()
    robot = RobotState([0.0, 0.0], 0.0, [0.5, 0.0], [10.0, 0.0])
    rows = []
    for n in args.sizes:
        people = crowd(n)
        t_plan = best_of(lambda p=people: plan(robot, p, params).to_json(), args.repeats)
        t_cls = best_of(lambda p=people: classify_groups(p, params), args.repeats)
        row = {"people": n, "plan_s": t_plan, "plan_us_per_person": 1e6 * t_plan / n,
               "classify_s": t_cls, "dense_s": None, "dense_over_classify": None,
               "same": None}
        if n <= args.dense_max:
            t_dense = best_of(lambda p=people: dense_groups(p, params), 1)
            row.update(dense_s=t_dense, dense_over_classify=t_dense / t_cls,
                       same=dense_groups(people, params) == classify_groups(people,
                                                                             params).groups)
        rows.append(row)
    n = min(max(args.sizes), LIMITS.max_people)
    with tempfile.TemporaryDirectory() as tmp:
        scene = {"robot": {"position": [0.0, 0.0], "heading": 0.0, "velocity": [0.5, 0.0],
                           "goal": [10.0, 0.0]},
                 "people": [{"id": p.id, "position": p.position.tolist(),
                             "velocity": p.velocity.tolist()} for p in crowd(n)]}
        f = Path(tmp) / "scene.json"
        f.write_text(json.dumps(scene))
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "plan", str(f)],
                              capture_output=True, text=True)
        t_cli = time.perf_counter() - t0
    cli = {"people": n, "cli_s": t_cli, "exit": proc.returncode}
    if args.json:
        print(json.dumps({"rows": rows, "cli": cli}))
    else:
        print(f"{'people':>7}{'plan s':>9}{'us/person':>11}{'classify s':>12}{'dense s':>9}"
              f"{'dense/cls':>11}{'same':>6}")
        for r in rows:
            dense = "" if r["dense_s"] is None else f"{r['dense_s']:.3f}"
            ratio = "" if r["dense_over_classify"] is None else f"{r['dense_over_classify']:.1f}"
            same = "" if r["same"] is None else ("yes" if r["same"] else "NO")
            print(f"{r['people']:>7}{r['plan_s']:>9.3f}{r['plan_us_per_person']:>11.1f}"
                  f"{r['classify_s']:>12.3f}{dense:>9}{ratio:>11}{same:>6}")
        print(f"comet-opt plan on {n} people: {t_cli:.2f} s wall (interpreter start and "
              f"imports included), exit {proc.returncode}")
        print(f"machine: {platform.processor() or platform.machine()}, "
              f"Python {platform.python_version()}")
    if args.out:
        Path(args.out).write_text(json.dumps({"rows": rows, "cli": cli}, indent=1) + "\n")
    return 0 if proc.returncode == 0 and all(r["same"] in (None, True) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
