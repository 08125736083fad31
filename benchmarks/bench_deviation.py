"""Speed of the exact deviation solver: compiled kernel, numpy reference, DAQP, batched.

Measured side by side in one run (ratios, not absolute times, are the point: machines are
noisy and CPUs differ). Problems are inflated random crowds' PFZs (octagon-inflated hulls of
1-4 people, so 8-12 edges each) in front of a robot at 1 m/s with t_h = 2 s, 1, 5, 10, 20 and
50 zones in both constraint modes (the *uniform* sets); the *mix* pools them all (1-50 zones,
both modes), the realistic mix of issue 15. Rows (us per solve: median and p90):

* ``exact``: :func:`comet_opt.solvers.exact.solve`, the compiled kernel (problem record built);
* ``exact-read``: the same, then its ``target`` and ``certificate`` read (they are built on
  first read; a planner reads ``mode`` and ``phi`` only, a checker reads these too);
* ``exact-kernel``: the compiled one-problem kernel alone on the record (what ``exact`` costs
  without building the Python result: the wrapper's share is ``exact`` minus this);
* ``exact-cold``: the same on a problem solved for the first time (its record built in the
  timing, as on a control tick);
* ``exact-numpy``: :func:`~comet_opt.solvers.exact.solve_reference`, the numpy reference;
* ``daqp-qp``: one direct ``daqp.solve`` call on a 2-variable QP of the same size,
  ``min |p - g|^2`` subject to the problem's E edge half-planes, each oriented to contain the
  robot (a feasible QP with E rows; matrices built before timing);
* ``exact-blocked``: ``exact`` on the problems that are not ``free`` (mode free returns after
  one point test);
* ``grid-3600``: avoid mode on a 0.1 deg grid (the reference a user would write first);
* ``batched-Nt``: :meth:`~comet_opt.solvers.batched.FlatBatch.from_arrays` then
  :func:`~comet_opt.solvers.batched.solve_flat` with N threads, end to end from arrays
  (vectorised packing included); ``batched-objects-Nt`` the same from fresh
  :class:`DeviationProblem` objects (:func:`~comet_opt.solvers.batched.pack_flat`: their
  fields and zones gathered in the timing, one pass in Python over the zones);
  ``batched-kernel-Nt`` the kernel alone on
  a packed batch. Problems per second; ``vs scalar`` against ``exact`` in a loop (one core).

The exact, exact-read, exact-kernel, exact-cold, exact-numpy and daqp-qp rows are timed in
turns (each repeat runs every solver over all problems, the order rotating), so that load
swings on a shared machine hit all of them alike.

``--agreement N`` solves N random problems (crowds, random polygons, far coordinates, both
modes) with the kernel, the batched path and the numpy reference and counts disagreements
(modes, zones, angles beyond 1e-12). ``--prop1 N`` times ``comet-opt prop1 --random N`` and
extrapolates to a million scenes. The ``targets`` of issue 15 are printed with their values
(on ``exact``), and beside them, as ``information``, the first ratio on ``exact-read`` and
both on the entry point alone (``exact_kernel_*``), which returns a plain tuple as
``daqp.solve`` does: the Python result is the difference.

    python benchmarks/bench_deviation.py [--json] [--out FILE.json] [--problems N]
        [--repeats N] [--batch N] [--threads N] [--agreement N] [--prop1 N]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from comet_opt import CometParams
from comet_opt.method.freezing_zone import inflate
from comet_opt.solvers import DeviationProblem, Zone, exact
from comet_opt.solvers.batched import MODE_NAMES, FlatBatch, pack_flat, solve_flat
from comet_opt.solvers.exact import blocked_mask, record, solve, solve_reference, warm_up

GRID = 3600          # brute-force reference: 0.1 deg steps
GRID_PHI = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
ZONES = (1, 5, 10, 20, 50)


def crowd_problem(rng, n_zones, constraint, offset=(0.0, 0.0)):
    params = CometParams()
    zones = []
    for _ in range(n_zones):
        ctr = rng.uniform([0.5, -3], [5, 3])
        pts = ctr + rng.normal(0, 0.4, (int(rng.integers(1, 5)), 2)) + offset
        zones.append(inflate(pts, params, float(rng.uniform(1, 8))))
    return DeviationProblem(np.asarray(offset, float), [1.0, 0.0],
                            np.asarray([10, rng.uniform(-2, 2)]) + offset, 2.0, tuple(zones),
                            constraint)


def random_problem(rng):
    """Random polygons, velocities, goals and caps anywhere around the robot (agreement)."""
    n = int(rng.integers(0, 9))
    off = rng.choice([0.0, 1e3, 5e6]) * rng.uniform(-1, 1, 2)
    zones = []
    for _ in range(n):
        ctr = rng.uniform(-3, 3, 2)
        pts = ctr + rng.normal(0, rng.uniform(0.2, 1.5), (int(rng.integers(3, 8)), 2)) + off
        zones.append(Zone(pts, None if rng.random() < 0.3 else float(rng.uniform(0, 10))))
    a = rng.uniform(-np.pi, np.pi)
    v = rng.uniform(0.2, 1.5) * np.array([np.cos(a), np.sin(a)])
    cap = float(rng.uniform(2, 12)) if rng.random() < 0.3 else np.inf
    return DeviationProblem(rng.uniform(-1, 1, 2) + off, v, rng.uniform(-8, 8, 2) + off,
                            float(rng.uniform(0.5, 4.0)), tuple(zones),
                            "endpoint" if rng.random() < 0.5 else "path", cap)


def fresh(p):
    """The same problem as a new object: no cached record (zones keep their edge rows)."""
    return DeviationProblem(p.position, p.velocity, p.goal, p.horizon, p.zones, p.constraint,
                            p.fallback_max_cohesion)


def read(problem):
    """:func:`solve`, then the result's fields that are built on first read."""
    res = solve(problem)
    return res.target, res.certificate


def brute_force(problem, grid=GRID_PHI):
    blocked = blocked_mask(problem, grid).any(axis=0)
    if not blocked[GRID // 2]:
        return 0.0
    free = np.flatnonzero(~blocked)
    if free.size == 0:
        return None
    return float(grid[free[np.argmin(problem.objective(grid[free]))]])


def daqp_qp(p):
    """``(H, f, A, bupper, blower, sense)`` of the same-sized QP (module docstring)."""
    rows, rhs = [], []
    for z in p.zones:
        if not z.has_interior:
            continue
        s = np.where(z.A @ p.position <= z.b, 1.0, -1.0)
        rows.append(z.A * s[:, None])
        rhs.append(z.b * s)
    A = np.ascontiguousarray(np.concatenate(rows)) if rows else np.zeros((0, 2))
    bu = np.concatenate(rhs) if rhs else np.zeros(0)
    return (2.0 * np.eye(2), -2.0 * np.asarray(p.goal, float), A, bu, np.full(bu.size, -1e30),
            np.zeros(bu.size, dtype=np.int32))


def time_each(fn, items, repeats):
    ts = []
    for _ in range(repeats):
        for x in items:
            t = time.perf_counter()
            fn(x)
            ts.append(time.perf_counter() - t)
    return np.array(ts) * 1e6


def time_interleaved(fns, items, repeats):
    """``{name: us per call}``: each repeat runs every solver over all items in turn (the order
    rotating between repeats), so that a load swing on a shared machine hits every solver
    alike while each loop runs in its own steady state (no solver evicts another's caches
    between two calls)."""
    ts = {name: [] for name in fns}
    names = list(fns)
    for rep in range(repeats):
        for name in names[rep % len(names):] + names[:rep % len(names)]:
            fn, arg = fns[name]
            args = [arg(x) for x in items]
            for a in args:
                t = time.perf_counter()
                fn(a)
                ts[name].append(time.perf_counter() - t)
    return {name: np.array(v) * 1e6 for name, v in ts.items()}


def stats(ts):
    return {"median_us": round(float(np.median(ts)), 3), "p90_us": round(float(np.percentile(
        ts, 90)), 3), "mean_us": round(float(np.mean(ts)), 3)}


def batched_rate(probs, n, threads, repeats=3):
    """End-to-end (fresh objects, pack + solve) and kernel-only problems per second."""
    reps = [probs[i % len(probs)] for i in range(n)]
    best_e2e = best_k = math.inf
    for _ in range(repeats):
        objs = [fresh(p) for p in reps]
        t0 = time.perf_counter()
        solve_flat(pack_flat(objs), threads)
        best_e2e = min(best_e2e, time.perf_counter() - t0)
        batch = pack_flat(objs)
        t0 = time.perf_counter()
        solve_flat(batch, threads)
        best_k = min(best_k, time.perf_counter() - t0)
    return n / best_e2e, n / best_k


def as_arrays(probs):
    """The problems as the arrays of :meth:`FlatBatch.from_arrays` (a sweep's own data)."""
    zs = [[z for z in p.zones if z.has_interior] for p in probs]
    flat = [z for zz in zs for z in zz]
    return dict(
        position=np.array([p.position for p in probs]),
        velocity=np.array([p.velocity for p in probs]), goal=np.array([p.goal for p in probs]),
        horizon=np.array([p.horizon for p in probs]),
        zone_counts=np.array([len(zz) for zz in zs]),
        edge_counts=np.array([len(z.A) for z in flat]),
        normals=np.concatenate([z.A for z in flat]),
        starts=np.concatenate([z.vertices for z in flat]),
        ends=np.concatenate([np.roll(z.vertices, -1, axis=0) for z in flat]),
        cohesion=np.array([np.nan if z.cohesion is None else z.cohesion for z in flat]),
        path=np.array([p.constraint == "path" for p in probs]),
        fallback_max_cohesion=np.array([p.fallback_max_cohesion for p in probs]))


def arrays_rate(probs, n, threads, repeats=3):
    """Problems per second of ``FlatBatch.from_arrays`` then ``solve_flat`` (end to end from
    arrays: vectorised packing, no Python per problem)."""
    arrays = as_arrays([probs[i % len(probs)] for i in range(n)])
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        solve_flat(FlatBatch.from_arrays(**arrays), threads)
        best = min(best, time.perf_counter() - t0)
    return n / best


def agreement(n, seed=1):
    """Kernel, batched and reference on ``n`` random problems: disagreements counted."""
    rng = np.random.default_rng(seed)
    half = n // 2
    probs = [random_problem(rng) for _ in range(half)]
    probs += [crowd_problem(rng, int(rng.integers(1, 51)), "endpoint" if i % 2 else "path",
                            offset=(0.0, 0.0) if i % 3 else tuple(rng.uniform(-1e6, 1e6, 2)))
              for i in range(n - half)]
    out = {"problems": n, "mode_or_zone_differ": 0, "angle_differ": 0, "max_angle_diff": 0.0,
           "batched_mode_or_zone_differ": 0, "batched_max_angle_diff": 0.0}
    t0 = time.perf_counter()
    batch = solve_flat(pack_flat(probs))
    for j, p in enumerate(probs):
        a, b = solve_reference(p), solve(p)
        if (a.mode, a.zone) != (b.mode, b.zone):
            out["mode_or_zone_differ"] += 1
        elif a.phi is not None:
            d = abs(a.phi - b.phi)
            out["max_angle_diff"] = max(out["max_angle_diff"], d)
            out["angle_differ"] += d > 1e-12
        zb = None if batch.zone[j] < 0 else int(batch.zone[j])
        if (MODE_NAMES[batch.mode[j]], zb) != (a.mode, a.zone):
            out["batched_mode_or_zone_differ"] += 1
        elif a.phi is not None:
            out["batched_max_angle_diff"] = max(out["batched_max_angle_diff"],
                                                abs(a.phi - float(batch.phi[j])))
    out["seconds"] = round(time.perf_counter() - t0, 1)
    out["modes"] = {m: int(np.sum(batch.mode == i)) for i, m in enumerate(MODE_NAMES)}
    return out


def prop1_seconds(n):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "prop1", "--random", str(n)],
                          capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise RuntimeError(proc.stderr.strip().splitlines()[-1])
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--out", help="also write the result to this JSON file")
    ap.add_argument("--problems", type=int, default=200, help="problems per configuration")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", type=int, default=20000, help="problems per batched run")
    ap.add_argument("--threads", type=int, default=2, help="threads of the parallel rows")
    ap.add_argument("--agreement", type=int, default=0, metavar="N",
                    help="also check the kernel against the reference on N random problems")
    ap.add_argument("--prop1", type=int, default=0, metavar="N",
                    help="also time `comet-opt prop1 --random N` (extrapolated to 1e6)")
    args = ap.parse_args(argv)
    import daqp

    t_warm = warm_up()
    from comet_opt.solvers import exact_numba

    t_warm += exact_numba.warm_up(batched=True)     # no batched row pays for a load
    rng = np.random.default_rng(0)
    kernel = exact._KERNEL[0]                         # the entry point exact.solve calls
    scratch = np.empty(exact._SCRATCH_SIZE)
    rows, pool = [], {name: [] for name in ("exact", "exact-read", "exact-kernel", "exact-cold",
                                            "exact-numpy", "daqp-qp")}
    by_zones: dict[int, list] = {n: [] for n in ZONES}
    scalar_mean, exact_ts, kernel_ts = {}, {}, {}
    for constraint in ("endpoint", "path"):
        for nz in ZONES:
            probs = [crowd_problem(rng, nz, constraint) for _ in range(args.problems)]
            by_zones[nz] += probs
            modes = [solve(p).mode for p in probs]           # records built once
            blocked = [p for p, m in zip(probs, modes, strict=True) if m != "free"]
            share = round(len(blocked) / len(probs), 2)
            qps = {id(p): daqp_qp(p) for p in probs}
            timed = time_interleaved({
                "exact": (solve, lambda p: p),
                "exact-read": (read, lambda p: p),
                "exact-kernel": (lambda a: kernel(*a), lambda p: (record(p), scratch)),
                "exact-cold": (solve, fresh),
                "exact-numpy": (solve_reference, lambda p: p),
                "daqp-qp": (lambda q: daqp.solve(*q), lambda p, qps=qps: qps[id(p)]),
            }, probs, args.repeats)
            timed["grid-3600"] = time_each(brute_force, probs[: max(20, len(probs) // 5)], 1)
            if blocked:
                timed["exact-blocked"] = time_each(solve, blocked, args.repeats)
            for name, ts in timed.items():
                if name in pool:
                    pool[name].append(ts)
                rows.append({"zones": nz, "constraint": constraint, "solver": name,
                             **stats(ts), "blocked_share": share})
            scalar_mean[(constraint, nz)] = float(np.mean(timed["exact"]))
            exact_ts[(constraint, nz)] = timed["exact"]
            kernel_ts[(constraint, nz)] = timed["exact-kernel"]
    mix = {name: np.concatenate(ts) for name, ts in pool.items()}
    for name, ts in mix.items():
        rows.append({"zones": "1-50", "constraint": "both", "solver": name, **stats(ts),
                     "blocked_share": None})
    # batched, end to end and kernel only, 1 and N threads, per zone count (both modes)
    brows = []
    for nz in ZONES:
        probs = by_zones[nz]
        n_b = args.batch if nz <= 10 else max(1000, args.batch // 5)
        scalar = 1e6 / np.mean([scalar_mean[(c, nz)] for c in ("endpoint", "path")])
        for th in sorted({1, args.threads}):
            arr = arrays_rate(probs, n_b, th)
            brows.append({"zones": nz, "constraint": "both", "threads": th,
                          "solver": f"batched-{th}t", "problems_per_s": round(arr),
                          "vs_scalar": round(arr / scalar, 1)})
            e2e, kern = batched_rate(probs, n_b, th)
            brows.append({"zones": nz, "constraint": "both", "threads": th,
                          "solver": f"batched-objects-{th}t", "problems_per_s": round(e2e),
                          "vs_scalar": round(e2e / scalar, 1)})
            brows.append({"zones": nz, "constraint": "both", "threads": th,
                          "solver": f"batched-kernel-{th}t", "problems_per_s": round(kern),
                          "vs_scalar": round(kern / scalar, 1)})
        brows.append({"zones": nz, "constraint": "both", "threads": 1, "solver": "exact-loop",
                      "problems_per_s": round(scalar), "vs_scalar": 1.0})
    all_probs = [p for nz in ZONES for p in by_zones[nz]]
    mix_scalar = 1e6 / float(np.mean(mix["exact"]))
    mix_e2e_1 = arrays_rate(all_probs, args.batch, 1)
    mix_e2e_n = arrays_rate(all_probs, args.batch, args.threads)
    brows.append({"zones": "1-50", "constraint": "both", "threads": 1, "solver": "batched-1t",
                  "problems_per_s": round(mix_e2e_1), "vs_scalar": round(mix_e2e_1 / mix_scalar,
                                                                        1)})
    brows.append({"zones": "1-50", "constraint": "both", "threads": args.threads,
                  "solver": f"batched-{args.threads}t", "problems_per_s": round(mix_e2e_n),
                  "vs_scalar": round(mix_e2e_n / mix_scalar, 1)})
    brows.append({"zones": "1-50", "constraint": "both", "threads": 1, "solver": "exact-loop",
                  "problems_per_s": round(mix_scalar), "vs_scalar": 1.0})
    mix_numpy = 1e6 / float(np.mean(mix["exact-numpy"]))
    brows.append({"zones": "1-50", "constraint": "both", "threads": 1,
                  "solver": "exact-numpy-loop", "problems_per_s": round(mix_numpy),
                  "vs_scalar": round(mix_numpy / mix_scalar, 2)})

    def rate(nz, th):
        return next(r["problems_per_s"] for r in brows
                    if r["zones"] == nz and r["solver"] == f"batched-{th}t")

    ten = np.concatenate([exact_ts[(c, 10)] for c in ("endpoint", "path")])
    ten_kernel = np.concatenate([kernel_ts[(c, 10)] for c in ("endpoint", "path")])
    med_mix = float(np.median(mix["exact"]))
    med_daqp = float(np.median(mix["daqp-qp"]))
    # the targets on exact.solve (its result, whose target and certificate are built
    # on first read)
    targets = {
        "exact_over_daqp_mix": {"value": round(med_mix / med_daqp, 3), "target": "<= 0.5"},
        "exact_median_10_zones_us": {"value": round(float(np.median(ten)), 2),
                                     "target": "<= 5"},
        "batched_1t_over_scalar_mix": {"value": round(mix_e2e_1 / mix_scalar, 1),
                                       "target": ">= 20"},
        "batched_1t_over_numpy_scalar_mix": {"value": round(mix_e2e_1 / mix_numpy, 1),
                                             "target": ">= 20"},
        f"batched_{args.threads}t_1_zone_per_s": {"value": rate(1, args.threads),
                                                  "target": ">= 1000000"},
        f"batched_{args.threads}t_10_zones_per_s": {"value": rate(10, args.threads),
                                                    "target": ">= 200000"},
    }
    # information beside them: the same ratio with the target and certificate read, and
    # with the compiled entry point alone, which returns a plain tuple as daqp.solve does
    # (the Python result is the difference)
    information = {
        "exact_read_over_daqp_mix": round(float(np.median(mix["exact-read"])) / med_daqp, 3),
        "exact_kernel_over_daqp_mix": round(float(np.median(mix["exact-kernel"])) / med_daqp,
                                            3),
        "exact_kernel_median_10_zones_us": round(float(np.median(ten_kernel)), 2),
    }
    for t in targets.values():
        op, bound = t["target"].split()
        t["holds"] = bool(t["value"] <= float(bound) if op == "<=" else t["value"] >=
                          float(bound))
    extra = {}
    if args.prop1:
        dt = prop1_seconds(args.prop1)
        targets["prop1_1e6_scenes_s"] = {"value": round(dt / args.prop1 * 1e6, 1),
                                         "target": "<= 120", "measured_scenes": args.prop1,
                                         "measured_s": round(dt, 2)}
        targets["prop1_1e6_scenes_s"]["holds"] = targets["prop1_1e6_scenes_s"]["value"] <= 120
    if args.agreement:
        extra["agreement"] = agreement(args.agreement)
    import numba

    meta = {"python": sys.version.split()[0], "numpy": np.__version__,
            "numba": numba.__version__, "daqp": getattr(daqp, "__version__", "?"),
            "machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "load_avg": [round(x, 2) for x in os.getloadavg()],
            "threads": args.threads, "warm_up_s": round(t_warm, 3),
            "problems_per_config": args.problems, "batch": args.batch}
    result = {"meta": meta, "rows": rows, "batched": brows, "targets": targets,
              "information": information, **extra}
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1))
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"exact deviation solver, us per solve ({meta})")
    print(f"{'constraint':<10}{'zones':>6}  {'solver':<14}{'median':>10}{'p90':>10}"
          f"{'vs exact':>10}{'not free':>10}")
    base = {(r["constraint"], r["zones"]): r["median_us"] for r in rows if r["solver"] == "exact"}
    for r in rows:
        share = "" if r["blocked_share"] is None else f"{r['blocked_share']:.2f}"
        print(f"{r['constraint']:<10}{r['zones']!s:>6}  {r['solver']:<14}{r['median_us']:>10.2f}"
              f"{r['p90_us']:>10.2f}{r['median_us'] / base[(r['constraint'], r['zones'])]:>10.2f}"
              f"{share:>10}")
    print("\nbatched, problems per second (packing included; from arrays unless 'objects')")
    print(f"{'zones':>6}  {'solver':<18}{'threads':>8}{'problems/s':>14}{'vs scalar':>11}")
    for r in brows:
        print(f"{r['zones']!s:>6}  {r['solver']:<18}{r['threads']:>8}{r['problems_per_s']:>14}"
              f"{r['vs_scalar']:>11.1f}")
    print("\ntargets (issue 15)")
    for k, t in targets.items():
        verdict = "holds" if t["holds"] else "MISSED"
        print(f"  {k:<32}{t['value']!s:>12}  {t['target']:<12}{verdict}")
    print("information (no target)")
    for k, v in information.items():
        print(f"  {k:<32}{v!s:>12}")
    if "agreement" in extra:
        print(f"\nagreement with the numpy reference: {extra['agreement']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
