"""Benchmark the unicycle MPC backends in one closed-loop scene (issue 4).

Every backend drives the same simulated TurtleBot 4 (N = 20, dt = 0.1 s) from (0, 0) to
(6, 0.5) through 10 moving freezing zones, with CoMet's deviation (exact solver) every step,
optionally (``--people K``) with ``K`` walking people as individual obstacles too.
Per backend: median and p90 of the backend solve time (``median_us``, ``p90_us``) and of the
whole ``MPCController.step`` call (``step_median_us``, ``step_p90_us``: zone prediction,
half-space selection, reference, solve, checks), success rate (steps whose command came from
the solver, not the braking fallback), the share of ``relaxed`` steps (a soft constraint could
not be met), the first-control error against ipopt converged to tol 1e-10 on the very same
problem (same half-spaces, person form and warm start, ``controller.last_problem``), and
smoothness (RMS linear and angular jerk of the executed speeds, sign changes of omega); the
smallest clearance to a zone (``min_clearance_m``) and to a person's safety disc
(``min_person_clearance_m``). All backends run in the same process, one after the other, so
the ratios (``speedup_vs_ipopt`` for the solve, ``step_speedup_vs_ipopt`` for the step) are
side by side. ``python_overhead_share`` (``py share``) is the step's own work around the backend
solve, ``(step median - solve median) / step median`` (issue 15 target: <= 0.30).

    python benchmarks/bench_mpc.py               # 150 steps (15 s) per backend
    python benchmarks/bench_mpc.py --people 10   # the same with 10 walking people
    python benchmarks/bench_mpc.py --long        # 400 steps (to the goal) per backend
    python benchmarks/bench_mpc.py --stages 15 --stage-dt 0.2 --people 10   # mpc-comet's 3 s
    python benchmarks/bench_mpc.py --json        # JSON list of rows
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from comet_opt.core.problem import DeviationProblem, Zone
from comet_opt.models import Unicycle, get_profile
from comet_opt.solvers.exact import solve as exact_solve
from comet_opt.solvers.mpc import (
    MPCController,
    MPCObservation,
    MPCSettings,
    available_backends,
    make_backend,
)

DT = 0.1


def scene(seed: int = 3, n_zones: int = 10):
    """10 inflated group zones scattered over the corridor, walking slowly."""
    rng = np.random.default_rng(seed)
    # One standing group right on the straight line, nine more scattered and walking.
    zones, vels = [Zone(np.array([[2.6, -0.3], [3.3, -0.4], [3.4, 0.5], [2.7, 0.6]]), 2.5)], \
        [np.zeros(2)]
    while len(zones) < n_zones:
        c = rng.uniform([1.0, -3.0], [7.0, 3.0])
        if np.hypot(*c) < 1.2 or np.hypot(*(c - [6.0, 0.5])) < 1.0 or \
                np.hypot(*(c - [3.0, 0.1])) < 1.0:
            continue
        a = rng.uniform(0, np.pi)
        hx, hy = rng.uniform(0.3, 0.5, 2)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        pts = c + np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]) @ R.T
        zones.append(Zone(pts, float(rng.uniform(1.0, 6.0))))
        vels.append(rng.normal(0.0, 0.1, 2))
    return zones, np.array(vels), np.array([6.0, 0.5])


def crowd(n_people: int, seed: int = 5):
    """``n_people`` individuals walking across the corridor (positions, velocities)."""
    rng = np.random.default_rng(seed)
    pos, vel = [], []
    while len(pos) < n_people:
        p = rng.uniform([1.0, -3.0], [7.0, 3.0])
        if np.hypot(*p) < 1.5 or np.hypot(*(p - [6.0, 0.5])) < 1.0:
            continue
        pos.append(p)
        vel.append([rng.normal(0.0, 0.2), -math.copysign(rng.uniform(0.2, 0.5), p[1])])
    return np.array(pos).reshape(-1, 2), np.array(vel).reshape(-1, 2)


def run(backend: str, steps: int, ref_every: int, profile, references, n_people: int = 0,
        stages: int = 20, stage_dt: float = 0.1) -> dict:
    zones, vels, goal = scene()
    P0, PV = crowd(n_people)
    ctrl = MPCController(profile, MPCSettings(N=stages, dt=stage_dt, backend=backend))
    reference = references(ctrl.ocp.person_form)
    R = profile.radius + ctrl.settings.person_radius + ctrl.settings.person_margin
    sim = Unicycle(DT / 5, "exact")
    x = np.zeros(5)
    solve_t, step_t, fallback, errs, vs, ws = [], [], [], [], [], []
    reached = False
    min_clear = min_person = math.inf
    relaxed = 0
    for i in range(steps):
        cur = [Zone(z.vertices + vels[j] * i * DT, z.cohesion) for j, z in enumerate(zones)]
        v_rob = 0.46 * np.array([math.cos(x[2]), math.sin(x[2])])
        dev = exact_solve(DeviationProblem(x[:2], v_rob, goal, 2.0, tuple(cur),
                                           constraint="path"))
        cmd = ctrl.step(MPCObservation(x, goal, dev, cur, vels, people=P0 + PV * i * DT,
                                       people_velocities=PV))
        relaxed += cmd.status == "relaxed"
        solve_t.append(cmd.solve_time)
        step_t.append(cmd.step_time)
        fallback.append(cmd.fallback)
        if i % ref_every == 0 and not cmd.fallback:
            sol = reference.solve(ctrl.last_problem)
            if sol.success:
                errs.append(max(abs(cmd.v - sol.X[1, 3]), abs(cmd.omega - sol.X[1, 4])))
        a, al = (cmd.v - x[3]) / DT, (cmd.omega - x[4]) / DT
        for _ in range(5):
            x = sim.step(x, [a, al])
        x[3], x[4] = cmd.v, cmd.omega
        vs.append(cmd.v)
        ws.append(cmd.omega)
        t = (i + 1) * DT
        min_clear = min(min_clear, min(float(np.max(z.A @ x[:2] - z.b - z.A @ (vels[j] * t)))
                                       for j, z in enumerate(zones)))
        if n_people:
            min_person = min(min_person,
                             float(np.min(np.hypot(*(P0 + PV * t - x[:2]).T))) - R)
        if np.hypot(*(x[:2] - goal)) < 0.15:
            reached = True          # goal within 0.15 m (SPEC §7 counts 0.3 m)
            if abs(x[3]) < 0.02:
                break
    v, w = np.array(vs), np.array(ws)
    jerk = np.diff(v, 2) / DT**2 if v.size > 2 else np.zeros(1)
    ajerk = np.diff(w, 2) / DT**2 if w.size > 2 else np.zeros(1)
    sig = np.sign(w[np.abs(w) > 1e-3])
    st, tt = np.array(solve_t) * 1e6, np.array(step_t) * 1e6
    return {
        "backend": backend,
        "steps": len(vs),
        "median_us": float(np.median(st)),
        "p90_us": float(np.percentile(st, 90)),
        "step_median_us": float(np.median(tt)),
        "step_p90_us": float(np.percentile(tt, 90)),
        "success_rate": float(1.0 - np.mean(fallback)),
        "relaxed_rate": relaxed / len(vs),
        "first_control_error": float(max(errs)) if errs else None,
        "first_control_error_median": float(np.median(errs)) if errs else None,
        "rms_jerk": float(np.sqrt(np.mean(jerk**2))),
        "rms_angular_jerk": float(np.sqrt(np.mean(ajerk**2))),
        "omega_sign_changes": int(np.sum(sig[1:] != sig[:-1])) if sig.size else 0,
        "reached_goal": reached,
        "final_distance_m": float(np.hypot(*(x[:2] - goal))),
        "min_clearance_m": float(min_clear),
        "people": n_people,
        "min_person_clearance_m": float(min_person) if n_people else None,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="closed-loop steps per backend")
    ap.add_argument("--long", action="store_true", help="400 steps per backend")
    ap.add_argument("--ref-every", type=int, default=3,
                    help="compare with converged ipopt every this many steps")
    ap.add_argument("--backends", nargs="*", default=None)
    ap.add_argument("--people", type=int, default=0,
                    help="walking people constrained individually (default 0)")
    ap.add_argument("--stages", type=int, default=20,
                    help="MPC stages N (default 20; mpc-comet plans with 15)")
    ap.add_argument("--stage-dt", type=float, default=0.1,
                    help="MPC stage length (s; default 0.1; mpc-comet: its 0.2 s period)")
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    args = ap.parse_args()
    steps = args.steps or (400 if args.long else 150)
    profile = get_profile("turtlebot4")
    cache: dict = {}

    def references(form: str):
        """ipopt at tol 1e-10 with the controller's person constraint form."""
        if form not in cache:
            cache[form] = make_backend("ipopt", profile, MPCSettings(
                N=args.stages, dt=args.stage_dt, backend="ipopt", tol=1e-10, max_iter=500,
                time_budget=10.0, person_constraint=form))
        return cache[form]

    rows = []
    for b in args.backends or available_backends():
        t0 = time.perf_counter()
        rows.append(run(b, steps, args.ref_every, profile, references, args.people,
                        args.stages, args.stage_dt))
        rows[-1]["wall_s"] = time.perf_counter() - t0
    ip = next((r for r in rows if r["backend"] == "ipopt"), None)
    for r in rows:
        # the controller's own work around the backend solve, as a share of the step
        r["python_overhead_us"] = r["step_median_us"] - r["median_us"]
        r["python_overhead_share"] = r["python_overhead_us"] / r["step_median_us"]
        r["speedup_vs_ipopt"] = ip["median_us"] / r["median_us"] if ip else None
        r["step_speedup_vs_ipopt"] = ip["step_median_us"] / r["step_median_us"] if ip \
            else None
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    hdr = (f"{'backend':16s} {'med us':>8s} {'p90 us':>8s} {'step med':>9s} {'step p90':>9s} "
           f"{'success':>7s} {'u0 err max':>10s} {'u0 err med':>10s} {'jerk':>6s} "
           f"{'ang jerk':>8s} {'w flips':>7s} {'goal':>5s} {'clear m':>7s} {'x ipopt':>7s} "
           f"{'step x':>6s} {'relaxed':>7s} {'person m':>8s} {'py share':>8s}")
    print(f"N = {args.stages}, dt = {args.stage_dt} s, 10 moving zones, {args.people} walking "
          f"people, turtlebot4, "
          f"{steps} steps max per backend; times in us (solve = backend, step = whole step())")
    print(hdr)
    for r in rows:
        e = r["first_control_error"]
        em = r["first_control_error_median"]
        print(f"{r['backend']:16s} {r['median_us']:8.0f} {r['p90_us']:8.0f} "
              f"{r['step_median_us']:9.0f} {r['step_p90_us']:9.0f} {r['success_rate']:7.2f} "
              f"{(e if e is not None else float('nan')):10.2e} "
              f"{(em if em is not None else float('nan')):10.2e} {r['rms_jerk']:6.2f} "
              f"{r['rms_angular_jerk']:8.2f} {r['omega_sign_changes']:7d} "
              f"{str(r['reached_goal']):>5s} {r['min_clearance_m']:7.3f} "
              f"{r['speedup_vs_ipopt'] or float('nan'):7.1f} "
              f"{r['step_speedup_vs_ipopt'] or float('nan'):6.1f} {r['relaxed_rate']:7.2f} "
              f"{(r['min_person_clearance_m'] if args.people else float('nan')):8.3f} "
              f"{r['python_overhead_share']:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
