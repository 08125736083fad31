"""Do the reactive crowds behave like people? And are they a fair test for the planners?

    python benchmarks/bench_crowds.py                      # crowd checks (~2-3 min on 1 core)
    python benchmarks/bench_crowds.py --ablations          # + the settings the choices replaced
    python benchmarks/bench_crowds.py --planners dwa dwa-comet mpc-comet --peds 20 40 \
        --seeds 10                                         # + planner collisions, split
    python benchmarks/bench_crowds.py --out out/bench_crowds.json

Crowd checks: a robot (the TurtleBot 2 profile, radius 0.177 m) stands still at the corridor's
start (1, 0) for 60 s among 30 people (seeds 0-19 unless ``--trials``/``--seed`` say
otherwise) in each crowd model; per trial ``crowd_overlap`` (share of samples in which two
people, at least one within 3 m of the robot, overlap), the same over the whole corridor,
whether anybody touched the robot, people's mean speed (present walking people), their goal
progress (velocity towards the group's goal over the preferred speed), arrivals per walking
person and the groups' spread (mean member distance to the centroid over the initial one).

Planner collisions (``--planners``): each planner through ``comet_opt.evaluation.trials`` on
the reactive scenarios, seeds ``--seed`` .. ``--seed + --seeds - 1``; every contact episode
(per person or wall, a run of touching samples) is *at-fault* when at its first sample the
robot moves faster than 0.05 m/s with a positive velocity component towards the person (or the
wall), else a *walk-in* (SPEC §7); also how far the person hit was from a constant-velocity
prediction made 1 s before the contact, and when and where contacts happen.

Prints tables and writes every row as JSON (``--out``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import statistics
import time
from pathlib import Path

import numpy as np

from comet_opt.core.planning import Command
from comet_opt.evaluation.metrics import crowd_overlap, min_gap
from comet_opt.evaluation.report import cell_stats
from comet_opt.evaluation.trials import EvalConfig, TrialSpec, simulate_spec
from comet_opt.models.profiles import get_profile
from comet_opt.simulation import run_trial
from comet_opt.simulation.scenario import OrcaParams, SocialForceParams, reactive, reactive_sfm

LIMITS = get_profile("turtlebot2")
PERSON_RADIUS = 0.3


class StandStill:
    """A planner that never moves."""

    def step(self, observation) -> Command:
        return Command(0.0, 0.0, True, "stand")


def _v1(peds: int, seed: int, time_limit: float):
    """The first version's setting: the same crowd, ``pysocialforce`` as first set up."""
    sc = reactive_sfm(peds, seed, time_limit=time_limit)
    crowd = dataclasses.replace(sc.crowd, params=None, entry=None)
    return dataclasses.replace(sc, name="reactive-v1", crowd=crowd)


#: label -> scenario builder (peds, seed, time_limit)
SETTINGS = {
    "reactive (ORCA)": lambda n, s, T: reactive(n, s, time_limit=T),
    "reactive-sfm": lambda n, s, T: reactive_sfm(n, s, time_limit=T),
    "v1 (pysocialforce as first set up)": _v1,
}
ABLATIONS = {
    "ORCA, CrowdNav's 10 neighbours, 0.01 m margin":
        lambda n, s, T: reactive(n, s, time_limit=T,
                                 orca=OrcaParams(max_neighbors=10, margin=0.01)),
    "ORCA, no re-entry":
        lambda n, s, T: reactive(n, s, time_limit=T, orca=OrcaParams(respawn=False)),
    "sfm without the body term":
        lambda n, s, T: reactive_sfm(n, s, time_limit=T, social_force=SocialForceParams(
            body_factor=0.0, contact_stiffness=0.0)),
}


def _groups(sc) -> list[np.ndarray]:
    slot = {int(i): k for k, i in enumerate(sc.crowd.ids)}
    return [np.array([slot[i] for i in g]) for g in sc.crowd.groups]


def crowd_row(label: str, builder, peds: int, seed: int, duration: float) -> dict:
    sc = builder(peds, seed, duration)
    t0 = time.process_time()
    tr = run_trial(sc, StandStill(), LIMITS, planner_name="stand-still")
    cpu = time.process_time() - t0
    P, V = tr.people_position, tr.people_velocity
    pref = np.hypot(*np.asarray(sc.crowd.velocity, float).reshape(-1, 2).T)
    walking = pref > 1e-9
    speed = np.hypot(V[..., 0], V[..., 1])
    goal = np.asarray(sc.crowd.goal, float)
    members = _groups(sc)
    gid = np.arange(P.shape[1])
    for g, m in enumerate(members):
        gid[m] = P.shape[1] + g
    # progress: velocity towards the group's goal (mean of its members' goals) / preferred speed
    prog = np.full(speed.shape, np.nan)
    for key in np.unique(gid[walking]):
        m = np.flatnonzero(gid == key)
        to_goal = goal[m].mean(axis=0) - P[:, m].mean(axis=1)            # (T, 2)
        u = to_goal / np.maximum(np.hypot(*to_goal.T), 1e-9)[:, None]
        prog[:, m] = np.einsum("tnk,tk->tn", V[:, m], u) / pref[m]
    # arrivals: re-entries (a jump of more than 5 m, or vanishing while waiting to re-enter);
    # without re-entry, coming within 1 m of the goal counts once
    jumps = np.hypot(*(np.diff(P, axis=0)).transpose(2, 0, 1))
    events = np.nansum(jumps > 5.0, axis=0) + \
        (np.isfinite(P[:-1, :, 0]) & ~np.isfinite(P[1:, :, 0])).sum(axis=0)
    near_goal = np.nanmin(np.hypot(*(P - goal[None]).transpose(2, 0, 1)), axis=0) < 1.0
    arrivals = np.maximum(events, near_goal.astype(int))[walking]
    spread = []
    for m in members:
        d0 = np.hypot(*(sc.crowd.position[m] - sc.crowd.position[m].mean(axis=0)).T).mean()
        here = np.all(np.isfinite(P[:, m, 0]), axis=1)          # samples with all present
        if d0 <= 0 or not here.any():
            continue
        Q = P[here][:, m]
        d = np.hypot(*(Q - Q.mean(axis=1, keepdims=True)).transpose(2, 0, 1)).mean(axis=1)
        spread.append(float(d.mean() / d0))
    gap = min_gap(tr.position, P, LIMITS.radius + PERSON_RADIUS)
    return {
        "setting": label, "peds": peds, "seed": seed, "duration": duration,
        "crowd_overlap": crowd_overlap(tr.position, P, PERSON_RADIUS),
        "overlap_anywhere": crowd_overlap(tr.position, P, PERSON_RADIUS, near=math.inf),
        "touched": bool(gap < 0), "min_gap": gap,
        "mean_speed": float(np.nanmean(speed[:, walking])),
        "speed_ratio": float(np.nanmean(speed[:, walking] / pref[walking])),
        "progress": float(np.nanmean(prog[:, walking])),
        "arrivals_per_walker": float(np.mean(arrivals)),
        "group_spread": float(np.nanmean(spread)) if spread else math.nan,
        "present": float(np.mean(np.isfinite(P[..., 0]))),
        "cpu_s": cpu,
    }


def contact_episodes(tr, robot_radius: float, person_radius: float) -> list[dict]:
    """Every contact episode of a trajectory, sample-based, classified per SPEC §7."""
    R, P, PV = tr.position, tr.people_position, tr.people_velocity
    vr = np.stack([tr.v * np.cos(tr.heading), tr.v * np.sin(tr.heading)], axis=1)
    T = R.shape[0]
    rel = P - R[:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    touching = np.nan_to_num(dist, nan=np.inf) < robot_radius + person_radius
    out = []
    lag = int(round(1.0 / tr.dt))
    for j in range(P.shape[1]):
        k = 0
        while k < T:
            if not touching[k, j]:
                k += 1
                continue
            start = k
            while k < T and touching[k, j]:
                k += 1
            toward = float(vr[start] @ rel[start, j])
            fault = tr.v[start] > 0.05 and toward > 0.0
            dev = math.nan
            if start >= lag and np.all(np.isfinite(P[start - lag:start + 1, j])):
                pred = P[start - lag, j] + PV[start - lag, j] * (lag * tr.dt)
                dev = float(np.hypot(*(P[start, j] - pred)))
            out.append({"what": "person", "t": float(tr.t[start]), "x": float(R[start, 0]),
                        "at_fault": bool(fault), "robot_speed": float(tr.v[start]),
                        "person_speed": float(np.hypot(*PV[start, j])), "cv_deviation": dev})
    walls = np.asarray(tr.scenario.walls, float).reshape(-1, 2, 2)
    for a, b in walls:
        d = b - a
        s = np.clip(((R - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        foot = a + s[:, None] * d
        away = R - foot
        wd = np.hypot(*away.T)
        touch = wd < robot_radius
        k = 0
        while k < T:
            if not touch[k]:
                k += 1
                continue
            start = k
            while k < T and touch[k]:
                k += 1
            fault = tr.v[start] > 0.05 and float(vr[start] @ (-away[start])) > 0.0
            out.append({"what": "wall", "t": float(tr.t[start]), "x": float(R[start, 0]),
                        "at_fault": bool(fault), "robot_speed": float(tr.v[start]),
                        "person_speed": math.nan, "cv_deviation": math.nan})
    return out


def _simulate(spec: TrialSpec):
    """``simulate_spec``, and the same for ``reactive-v1`` (not a named scenario)."""
    config = EvalConfig()
    if spec.scenario != "reactive-v1":
        return simulate_spec(spec, config)
    from comet_opt.planners import PlannerContext, make_planner
    from comet_opt.simulation.simulator import SimConfig

    ctx = PlannerContext(LIMITS, config.dt, config.comet_params(), seed=spec.seed)
    sc = _v1(spec.peds, spec.seed, 60.0)
    return run_trial(sc, make_planner(spec.planner, ctx), LIMITS, SimConfig(dt=config.dt),
                     spec.planner)


def planner_row(spec: TrialSpec) -> dict:
    t0 = time.process_time()
    tr = _simulate(spec)
    cpu = time.process_time() - t0
    eps = contact_episodes(tr, tr.robot_radius, tr.person_radius)
    people = [e for e in eps if e["what"] == "person"]
    gap = min_gap(tr.position, tr.people_position, tr.robot_radius + tr.person_radius)
    reached = bool(np.hypot(*(tr.position[-1] - tr.scenario.goal)) <= tr.goal_tolerance)
    return {
        "scenario": spec.scenario, "peds": spec.peds, "planner": spec.planner, "seed": spec.seed,
        "success": reached, "collision_any": bool(gap < 0 or any(e["what"] == "wall"
                                                                  for e in eps)),
        "collision_people": bool(people) or bool(gap < 0),
        "collision_at_fault": any(e["at_fault"] for e in eps),
        "walk_in_only": bool(eps) and not any(e["at_fault"] for e in eps),
        "episodes": eps, "between_samples_only": bool(gap < 0 and not people),
        "crowd_overlap": crowd_overlap(tr.position, tr.people_position, tr.person_radius),
        "min_gap": gap, "duration": float(tr.t[-1]), "cpu_s": cpu,
    }


def _crowd_job(args):
    label, peds, seed, duration, ablation = args
    table = ABLATIONS if ablation else SETTINGS
    return crowd_row(label, table[label], peds, seed, duration)


def _map(fn, work, jobs):
    if jobs <= 1:
        return [fn(w) for w in work]
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(jobs) as pool:
        return pool.map(fn, work, chunksize=1)


def _fmt_rate(values) -> str:
    s = cell_stats([float(v) for v in values], rate=True)
    return f"{s['mean']:.2f} [{s['lo']:.2f}, {s['hi']:.2f}]"


def print_crowd_table(rows: list[dict]) -> None:
    print(f"\n{'setting':48s} {'overlap':>8s} {'max':>6s} {'anywhere':>8s} "
          f"{'touched (95% CI)':>18s} {'speed':>6s} {'ratio':>6s} {'progress':>8s} "
          f"{'arrivals':>8s} {'spread':>6s} {'cpu s':>6s}")
    for label in dict.fromkeys(r["setting"] for r in rows):
        rs = [r for r in rows if r["setting"] == label]
        print(f"{label:48s} {statistics.mean(r['crowd_overlap'] for r in rs):8.4f} "
              f"{max(r['crowd_overlap'] for r in rs):6.3f} "
              f"{statistics.mean(r['overlap_anywhere'] for r in rs):8.4f} "
              f"{_fmt_rate(r['touched'] for r in rs):>18s} "
              f"{statistics.mean(r['mean_speed'] for r in rs):6.2f} "
              f"{statistics.mean(r['speed_ratio'] for r in rs):6.2f} "
              f"{statistics.mean(r['progress'] for r in rs):8.2f} "
              f"{statistics.mean(r['arrivals_per_walker'] for r in rs):8.2f} "
              f"{np.nanmean([r['group_spread'] for r in rs]):6.2f} "
              f"{statistics.median(r['cpu_s'] for r in rs):6.2f}")


def _median(xs) -> str:
    return f"{statistics.median(xs):.2f}" if xs else "-"


def print_planner_table(rows: list[dict]) -> None:
    print(f"\n{'scenario':13s} {'peds':>4s} {'planner':10s} {'n':>3s} {'success':>7s} "
          f"{'collision (95% CI)':>19s} {'at-fault':>19s} {'walk-in only':>12s} "
          f"{'episodes':>8s} {'at-fault':>8s} {'wall':>4s} {'t med':>5s} {'x med':>5s} "
          f"{'cv dev med':>10s} {'overlap':>7s} {'gap med':>7s}")
    keys = dict.fromkeys((r["scenario"], r["peds"], r["planner"]) for r in rows)
    for sc, peds, pl in keys:
        rs = [r for r in rows if (r["scenario"], r["peds"], r["planner"]) == (sc, peds, pl)]
        eps = [e for r in rs for e in r["episodes"]]
        pe = [e for e in eps if e["what"] == "person"]
        dev = [e["cv_deviation"] for e in pe if math.isfinite(e["cv_deviation"])]
        print(f"{sc:13s} {peds:4d} {pl:10s} {len(rs):3d} "
              f"{statistics.mean(r['success'] for r in rs):7.2f} "
              f"{_fmt_rate(r['collision_any'] for r in rs):>19s} "
              f"{_fmt_rate(r['collision_at_fault'] for r in rs):>19s} "
              f"{statistics.mean(r['walk_in_only'] for r in rs):12.2f} "
              f"{len(eps):8d} {sum(e['at_fault'] for e in eps):8d} "
              f"{sum(e['what'] == 'wall' for e in eps):4d} "
              f"{_median([e['t'] for e in pe]):>5s} {_median([e['x'] for e in pe]):>5s} "
              f"{_median(dev):>10s} {statistics.mean(r['crowd_overlap'] for r in rs):7.4f} "
              f"{_median([r['min_gap'] for r in rs]):>7s}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peds-stand", type=int, default=30, help="crowd of the stand-still test")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument("--no-crowd", action="store_true", help="skip the stand-still checks")
    ap.add_argument("--planners", nargs="*", default=[])
    ap.add_argument("--scenarios", nargs="*", default=["reactive", "reactive-sfm"],
                    help="named scenarios, or reactive-v1 (the first pysocialforce setting)")
    ap.add_argument("--peds", type=int, nargs="*", default=[20, 40])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="out/bench_crowds.json")
    args = ap.parse_args()
    seeds = list(range(args.seed, args.seed + args.trials))
    result: dict = {"robot": "turtlebot2", "robot_radius": LIMITS.radius,
                    "person_radius": PERSON_RADIUS, "cpus": os.cpu_count()}
    t0 = time.perf_counter()
    if not args.no_crowd:
        work = [(label, args.peds_stand, s, args.duration, False) for label in SETTINGS
                for s in seeds]
        if args.ablations:
            work += [(label, args.peds_stand, s, args.duration, True) for label in ABLATIONS
                     for s in seeds]
        rows = _map(_crowd_job, work, args.jobs)
        result["stand_still"] = {"peds": args.peds_stand, "duration": args.duration,
                                 "seeds": seeds, "robot_at": [1.0, 0.0], "rows": rows}
        print(f"stand-still robot at (1, 0), {args.peds_stand} people, {args.duration:.0f} s, "
              f"seeds {seeds[0]}-{seeds[-1]}, TurtleBot 2 (radius {LIMITS.radius} m)")
        print_crowd_table(rows)
    if args.planners:
        pseeds = list(range(args.seed, args.seed + args.seeds))
        specs = [TrialSpec(sc, n, p, s) for sc in args.scenarios for n in args.peds
                 for p in args.planners for s in pseeds]
        rows = _map(planner_row, specs, args.jobs)
        result["planners"] = {"seeds": pseeds, "rows": rows}
        print(f"\nplanner collisions, seeds {pseeds[0]}-{pseeds[-1]} (episode counts, "
              "medians over person contacts: time, robot x, distance of the person from a "
              "1 s constant-velocity prediction)")
        print_planner_table(rows)
    result["wall_s"] = time.perf_counter() - t0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"\nwall {result['wall_s']:.0f} s; rows in {out}")


if __name__ == "__main__":
    main()
