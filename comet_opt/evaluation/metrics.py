"""Evaluation metrics of SPEC §7 as pure functions on trajectories (arrays in, numbers out).

Every function takes plain arrays (positions in m, times in s, angles in rad) so that it can be
checked on hand-made trajectories; :func:`trial_metrics` applies them all to a recorded
:class:`~comet_opt.simulation.Trajectory` and returns one CSV row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from shapely.geometry import MultiPoint, Point

from comet_opt.solvers.problem import wrap_angle

__all__ = ["average_deviation_deg", "path_length", "normalized_path_length", "freeze_mask",
           "freeze_events", "time_to_goal", "success", "min_gap", "group_intrusions",
           "smoothness", "crowd_overlap", "trial_metrics", "METRIC_COLUMNS"]

#: Columns of one trial row, in CSV order (after scenario, peds, planner, seed).
METRIC_COLUMNS = ("success", "collision", "frozen", "freeze_events", "avg_deviation_deg",
                  "path_length_norm", "time_to_goal", "min_distance", "intrusions_low",
                  "intrusions_medium", "intrusions_high", "rms_lin_acc", "rms_ang_acc",
                  "rms_lin_jerk", "rms_ang_jerk", "infeasible_steps", "fallback_steps",
                  "duration")


def average_deviation_deg(heading: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """Mean over time of ``|heading - angle(goal - start)|`` in degrees (SPEC §7).

    ``heading`` is sampled at equal time steps (rad); the angle is wrapped to [0, 180] deg.

    >>> average_deviation_deg(np.array([0.0, np.pi / 2]), np.zeros(2), np.array([1.0, 0.0]))
    45.0
    """
    heading = np.asarray(heading, float)
    if heading.size == 0:
        return math.nan
    d = np.asarray(goal, float) - np.asarray(start, float)
    ref = math.atan2(d[1], d[0])
    return float(np.degrees(np.mean(np.abs(wrap_angle(heading - ref)))))


def path_length(position: np.ndarray) -> float:
    """Length (m) of the polyline through ``position`` (shape ``(T, 2)``)."""
    P = np.asarray(position, float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(P, axis=0).T))) if P.shape[0] > 1 else 0.0


def normalized_path_length(position: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """Path length / straight start-goal distance (SPEC §7; >= 1 for a path that arrives).

    >>> normalized_path_length(np.array([[0, 0], [1, 1], [2, 0]]), [0, 0], [2, 0]).round(4)
    np.float64(1.4142)
    """
    L = float(np.hypot(*(np.asarray(goal, float) - np.asarray(start, float))))
    if L <= 0:
        return math.nan
    return path_length(position) / L


def freeze_mask(speed: np.ndarray, admissible: np.ndarray, at_goal: np.ndarray, dt: float,
                static_speed: float = 0.1, min_duration: float = 1.0) -> np.ndarray:
    """Per step: is the robot frozen? (SPEC §7).

    Frozen when the planner found no admissible command (``admissible`` false), or when the
    speed stays below ``static_speed`` for at least ``min_duration`` (s) while not at the
    goal (every step of such a run counts).

    Parameters
    ----------
    speed : (T,) array
        Speed (m/s).
    admissible : (T,) bool array
        The planner's flag per step.
    at_goal : (T,) bool array
        Within the goal tolerance.
    dt : float
        Sample period (s).
    static_speed : float
        Speed below which the robot counts as stopped (m/s).
    min_duration : float
        Shortest stop (s) that counts as a freeze.
    """
    speed = np.asarray(speed, float)
    frozen = ~np.asarray(admissible, bool)
    slow = (speed < static_speed) & ~np.asarray(at_goal, bool)
    need = max(1, int(math.ceil(min_duration / dt - 1e-9)))
    k = 0
    n = slow.size
    while k < n:
        if slow[k]:
            j = k
            while j < n and slow[j]:
                j += 1
            if j - k >= need:
                frozen[k:j] = True
            k = j
        else:
            k += 1
    return frozen


def freeze_events(frozen: np.ndarray) -> int:
    """Number of separate frozen runs (rising edges) in a per-step mask.

    >>> freeze_events(np.array([0, 1, 1, 0, 1, 0], bool))
    2
    """
    f = np.asarray(frozen, bool).astype(int)
    if f.size == 0:
        return 0
    return int(f[0] + np.count_nonzero(np.diff(f) == 1))


def time_to_goal(t: np.ndarray, position: np.ndarray, goal: np.ndarray,
                 tolerance: float = 0.3) -> float:
    """First time (s) the robot is within ``tolerance`` of the goal, NaN if never."""
    d = np.hypot(*(np.asarray(position, float) - np.asarray(goal, float)).T)
    hit = np.flatnonzero(d <= tolerance)
    return float(np.asarray(t, float)[hit[0]]) if hit.size else math.nan


def success(t: np.ndarray, position: np.ndarray, goal: np.ndarray, time_limit: float,
            tolerance: float = 0.3) -> bool:
    """Goal within ``tolerance`` before ``time_limit`` (SPEC §7)."""
    ttg = time_to_goal(t, position, goal, tolerance)
    return bool(math.isfinite(ttg) and ttg <= time_limit + 1e-9)


def min_gap(robot: np.ndarray, people: np.ndarray, contact: float,
            max_jump: float = 1.0) -> float:
    """Smallest robot-person gap (m): centre distance minus ``contact`` (robot + person radius).

    Between consecutive samples both move linearly, so the minimum of the relative distance
    over each interval is taken in closed form, not just at the samples; intervals where a
    person jumps by more than ``max_jump`` (wrapping around the corridor, entering the scene)
    or is absent (NaN) count at their samples only. Negative = collision. ``inf`` with nobody.

    Parameters
    ----------
    robot : (T, 2) array
        Robot positions (m).
    people : (T, N, 2) array
        Person positions (m), NaN where absent.
    contact : float
        Robot radius + person radius (m).
    max_jump : float
        Largest displacement per interval (m) treated as continuous motion.
    """
    R = np.asarray(robot, float).reshape(-1, 2)
    P = np.asarray(people, float).reshape(R.shape[0], -1, 2)
    if P.shape[1] == 0:
        return math.inf
    D = P - R[:, None, :]                                   # (T, N, 2)
    dist = np.hypot(D[..., 0], D[..., 1])
    best = np.nanmin(dist) if np.isfinite(dist).any() else math.inf
    if R.shape[0] > 1:
        D0, D1 = D[:-1], D[1:]
        dD = D1 - D0
        jump = np.hypot(*(P[1:] - P[:-1]).transpose(2, 0, 1))
        ok = np.isfinite(jump) & (jump <= max_jump)
        L2 = np.einsum("tnk,tnk->tn", dD, dD)
        s = np.clip(-np.einsum("tnk,tnk->tn", D0, dD) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
        M = D0 + s[..., None] * dD
        dmin = np.hypot(M[..., 0], M[..., 1])
        if ok.any():
            best = min(best, float(np.min(dmin[ok])))
    return float(best - contact)


def crowd_overlap(robot_positions: np.ndarray, people_positions: np.ndarray,
                  person_radius: float, near: float = 3.0) -> float:
    """Share of samples in which two people overlap near the robot (a crowd-model check).

    A sample counts when some pair of present people has a centre distance below
    ``2 * person_radius`` and at least one of the two is within ``near`` (m) of the robot.
    The share is taken over all ``T`` samples (NaN when there are none); absent people (NaN
    rows) are ignored. It measures the crowd model, not the planner: people who walk through
    each other beside the robot make its collisions meaningless.

    Parameters
    ----------
    robot_positions : (T, 2) array
        Robot positions (m).
    people_positions : (T, N, 2) array
        Person positions (m), NaN where absent.
    person_radius : float
        Body radius of a person (m).
    near : float
        Distance (m) from the robot within which an overlap counts.

    Examples
    --------
    Two people 0.5 m apart (radius 0.3 m: overlapping) 1 m from the robot in the first
    sample, 2.5 m from the robot's new place (beyond ``near = 2``) in the second, with a third
    person absent throughout:

    >>> R = np.array([[0.0, 0.0], [-1.5, 0.0]])
    >>> P = np.array([[[1.0, 0.0], [1.5, 0.0], [np.nan, np.nan]]] * 2)
    >>> crowd_overlap(R, P, 0.3, near=2.0)
    0.5
    """
    R = np.asarray(robot_positions, float).reshape(-1, 2)
    T = R.shape[0]
    if T == 0:
        return math.nan
    P = np.asarray(people_positions, float).reshape(T, -1, 2)
    contact = 2.0 * float(person_radius)
    hits = 0
    for k in range(T):
        Q = P[k][np.all(np.isfinite(P[k]), axis=1)]
        if Q.shape[0] < 2:
            continue
        close = np.hypot(*(Q - R[k]).T) <= near
        if not close.any():
            continue
        d = np.hypot(*(Q[close][:, None, :] - Q[None, :, :]).transpose(2, 0, 1))
        d[np.arange(d.shape[0]), np.flatnonzero(close)] = np.inf     # a person and itself
        hits += bool(np.any(d < contact))
    return hits / T


def group_intrusions(robot: np.ndarray, people: np.ndarray, people_ids: np.ndarray,
                     groups: Sequence[tuple[Sequence[int], str]], robot_radius: float
                     ) -> dict[str, int]:
    """Entries of the robot's disc into the convex hull of a group, counted by cohesion level.

    An intrusion is one entry: a run of samples where the distance from the robot centre to
    the hull of the group's current member positions (a polygon, a segment for two members)
    is below ``robot_radius``. ``groups`` are ``(member ids, level)`` pairs for groups of two
    or more; levels are ``low``, ``medium`` and ``high``.
    """
    R = np.asarray(robot, float).reshape(-1, 2)
    P = np.asarray(people, float).reshape(R.shape[0], -1, 2)
    slot = {int(i): k for k, i in enumerate(people_ids)}
    out = {"low": 0, "medium": 0, "high": 0}
    for ids, level in groups:
        idx = [slot[i] for i in ids if i in slot]
        if len(idx) < 2 or level not in out:
            continue
        G = P[:, idx]                                            # (T, n, 2)
        inside_prev = False
        for k in range(R.shape[0]):
            pts = G[k][np.all(np.isfinite(G[k]), axis=1)]
            inside = False
            if pts.shape[0] >= 2:
                c = pts.mean(axis=0)
                reach = float(np.max(np.hypot(*(pts - c).T))) + robot_radius
                if np.hypot(*(R[k] - c)) < reach:
                    hull = MultiPoint([tuple(p) for p in pts]).convex_hull
                    inside = hull.distance(Point(*R[k])) < robot_radius
            if inside and not inside_prev:
                out[level] += 1
            inside_prev = inside
    return out


def smoothness(v: np.ndarray, w: np.ndarray, dt: float) -> dict[str, float]:
    """RMS of linear/angular acceleration and jerk of the executed speeds (SPEC §7).

    Finite differences: ``a_k = (v_{k+1} - v_k) / dt``, ``j_k = (a_{k+1} - a_k) / dt``.

    >>> smoothness(np.array([0.0, 0.1, 0.2, 0.3]), np.zeros(4), 0.1)["rms_lin_acc"]
    1.0
    """
    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x * x))) if x.size else 0.0

    v = np.asarray(v, float)
    w = np.asarray(w, float)
    a, al = np.diff(v) / dt, np.diff(w) / dt
    return {"rms_lin_acc": round(rms(a), 12), "rms_ang_acc": round(rms(al), 12),
            "rms_lin_jerk": round(rms(np.diff(a) / dt), 12),
            "rms_ang_jerk": round(rms(np.diff(al) / dt), 12)}


def trial_metrics(tr, static_speed: float = 0.1) -> dict[str, float | int | bool]:
    """All SPEC §7 metrics of one :class:`~comet_opt.simulation.Trajectory`.

    Deviation, freezing and smoothness are taken over the trial up to its end (arrival or
    time limit); the path length is the whole driven path over the start-goal distance.
    """
    sc = tr.scenario
    d_goal = np.hypot(*(tr.position - sc.goal).T)
    at_goal = d_goal <= tr.goal_tolerance
    adm = np.append(tr.admissible, True)                       # no command at the last sample
    frozen = freeze_mask(tr.v, adm, at_goal, tr.dt, static_speed)
    contact = tr.robot_radius + tr.person_radius
    gap = min_gap(tr.position, tr.people_position, contact)
    levels = [(g.ids, g.level) for g in tr.groups if g.level]
    intr = group_intrusions(tr.position, tr.people_position, tr.people_ids, levels,
                            tr.robot_radius)
    ttg = time_to_goal(tr.t, tr.position, sc.goal, tr.goal_tolerance)
    row: dict[str, float | int | bool] = {
        "success": success(tr.t, tr.position, sc.goal, sc.time_limit, tr.goal_tolerance),
        "collision": bool(gap < 0.0),
        "frozen": bool(frozen.any()),
        "freeze_events": freeze_events(frozen),
        "avg_deviation_deg": average_deviation_deg(tr.heading[:-1] if tr.heading.size > 1
                                                   else tr.heading, sc.start, sc.goal),
        "path_length_norm": normalized_path_length(tr.position, sc.start, sc.goal),
        "time_to_goal": ttg,
        "min_distance": gap,
        "intrusions_low": intr["low"],
        "intrusions_medium": intr["medium"],
        "intrusions_high": intr["high"],
        **smoothness(tr.v, tr.w, tr.dt),
        "infeasible_steps": sum(m == "infeasible" for m in tr.mode),
        "fallback_steps": sum(m == "fallback" for m in tr.mode),
        "duration": float(tr.t[-1]),
    }
    return row
