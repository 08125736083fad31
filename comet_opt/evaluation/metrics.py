"""Evaluation metrics of SPEC §7 as pure functions on trajectories (arrays in, numbers out).

The environment, not the planner, judges every outcome, the same way for every planner and
from the trajectory alone (the CrowdNav convention): collisions with people and with walls
(:func:`contact_episodes`, each episode at fault or a walk-in), freezing (:func:`halted_mask`:
halted for at least 1 s away from the goal), the steps whose dynamic window held no admissible
command (:func:`no_admissible_mask`, Fox et al.'s braking test on the robot's state and the
bodies and walls around it, reported apart), success and collision-free success. Planners'
own flags (``Trajectory.admissible``, modes) are informational.

Every function takes plain arrays (positions in m, times in s, angles in rad) so that it can be
checked on hand-made trajectories; :func:`trial_metrics` applies them all to a recorded
:class:`~comet_opt.simulation.Trajectory` and returns one CSV row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely.geometry import MultiPoint, Point

from comet_opt.core.types import wrap_angle

__all__ = ["average_deviation_deg", "path_length", "normalized_path_length", "halted_mask",
           "freeze_mask", "freeze_events", "time_to_goal", "success", "min_gap",
           "group_intrusions", "smoothness", "Contact", "contact_episodes", "wall_gaps",
           "no_admissible_mask", "crowd_overlap", "trial_metrics", "METRIC_COLUMNS",
           "AT_FAULT_SPEED"]

#: Columns of one trial row, in CSV order (after scenario, peds, planner, seed).
METRIC_COLUMNS = ("success", "collision", "frozen", "freeze_events", "avg_deviation_deg",
                  "path_length_norm", "time_to_goal", "min_distance", "intrusions_low",
                  "intrusions_medium", "intrusions_high", "rms_lin_acc", "rms_ang_acc",
                  "rms_lin_jerk", "rms_ang_jerk", "infeasible_steps", "fallback_steps",
                  "duration", "collision_people", "collision_wall", "collision_at_fault",
                  "walk_ins", "no_admissible_steps", "success_collision_free", "crowd_overlap")
#: Speed (m/s) above which the robot is moving at the first instant of a contact (SPEC §7).
AT_FAULT_SPEED = 0.05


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


def halted_mask(speed: np.ndarray, at_goal: np.ndarray, dt: float,
                static_speed: float = 0.1, min_duration: float = 1.0) -> np.ndarray:
    """Per sample: is the robot frozen? (SPEC §7, revised: the paper's "halted/froze").

    Frozen when the speed stays below ``static_speed`` for at least ``min_duration`` (s) while
    the robot is not within the goal tolerance; every sample of such a run counts (a run of
    ``n`` samples lasts ``n dt``). A step with no admissible command is not a freeze
    (:func:`no_admissible_mask` counts those apart).

    >>> halted_mask(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5]), np.zeros(7, bool), 0.2)
    array([False,  True,  True,  True,  True,  True, False])

    Parameters
    ----------
    speed : (T,) array
        Speed (m/s); its magnitude is used (a reversing robot is moving).
    at_goal : (T,) bool array
        Within the goal tolerance.
    dt : float
        Sample period (s).
    static_speed : float
        Speed below which the robot counts as stopped (m/s).
    min_duration : float
        Shortest stop (s) that counts as a freeze.
    """
    speed = np.abs(np.asarray(speed, float))
    slow = (speed < static_speed) & ~np.asarray(at_goal, bool)
    frozen = np.zeros(slow.shape, bool)
    need = max(1, int(math.ceil(min_duration / dt - 1e-9)))
    for a, b in _runs(slow):
        if b - a >= need:
            frozen[a:b] = True
    return frozen


def freeze_mask(speed: np.ndarray, at_goal: np.ndarray, dt: float,
                static_speed: float = 0.1, min_duration: float = 1.0) -> np.ndarray:
    """The freezing of SPEC §7: :func:`halted_mask`."""
    return halted_mask(speed, at_goal, dt, static_speed, min_duration)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` of each run of True in a 1-D boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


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


@dataclass(frozen=True)
class Contact:
    """One contact episode (SPEC §7): a run of intervals in which the robot's disc overlaps a
    person's disc (``kind="person"``) or a wall (``kind="wall"``).

    Attributes
    ----------
    kind : {"person", "wall"}
    index : int
        The person's slot in the trajectory's people arrays, or the wall's index.
    start : int
        Sample index of the interval in which the episode begins.
    time : float
        Its first instant (s).
    speed : float
        The robot's speed (m/s) at that instant.
    approach : float
        The robot's velocity component towards the person (or the wall's nearest point) at
        that instant (m/s); positive = moving towards it.
    """

    kind: str
    index: int
    start: int
    time: float
    speed: float
    approach: float

    @property
    def at_fault(self) -> bool:
        """The robot moved faster than :data:`AT_FAULT_SPEED` towards the body or wall at the
        first instant; otherwise a walk-in (it was stopped or moving away)."""
        return self.speed > AT_FAULT_SPEED and self.approach > 0.0


def _robot_velocity(heading: np.ndarray, v: np.ndarray, k: int, s: float) -> np.ndarray:
    """The robot's ground velocity between samples ``k`` and ``k + 1`` at fraction ``s``
    (speed and heading interpolated linearly, the heading along the shorter turn)."""
    k1 = min(k + 1, v.size - 1)
    sp = (1.0 - s) * v[k] + s * v[k1]
    h = heading[k] + s * float(wrap_angle(heading[k1] - heading[k]))
    return sp * np.array([math.cos(h), math.sin(h)])


def _entry(D0: np.ndarray, dD: np.ndarray, c: np.ndarray) -> np.ndarray:
    """First ``s`` in [0, 1] with ``|D0 + s dD| < c`` per row (NaN where none): closed form
    of the quadratic ``|dD|^2 s^2 + 2 (D0 . dD) s + |D0|^2 - c^2 = 0``."""
    a = np.einsum("...k,...k->...", dD, dD)
    b = np.einsum("...k,...k->...", D0, dD)
    d = np.einsum("...k,...k->...", D0, D0) - c * c
    out = np.full(d.shape, np.nan)
    out[d < 0.0] = 0.0
    disc = b * b - a * d
    with np.errstate(invalid="ignore", divide="ignore"):
        root = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    hit = (d >= 0.0) & (a > 0.0) & (disc > 0.0) & (root >= 0.0) & (root <= 1.0)
    # strictly inside somewhere in the interval: the minimum of |D| is below c
    out[hit] = root[hit]
    return out


def wall_gaps(position: np.ndarray, walls: np.ndarray, radius: float) -> np.ndarray:
    """Gap (m) between the robot's disc at each position and each wall segment, ``(T, K)``
    (centre distance to the segment minus ``radius``; negative = contact)."""
    R = np.asarray(position, float).reshape(-1, 2)
    W = np.asarray(walls, float).reshape(-1, 2, 2)
    if W.shape[0] == 0:
        return np.zeros((R.shape[0], 0))
    A, AB = W[:, 0], W[:, 1] - W[:, 0]
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-12)
    px = R[:, None, 0] - A[None, :, 0]
    py = R[:, None, 1] - A[None, :, 1]
    t = np.clip((px * AB[:, 0] + py * AB[:, 1]) / L2, 0.0, 1.0)
    return np.hypot(px - t * AB[:, 0], py - t * AB[:, 1]) - radius


def contact_episodes(position: np.ndarray, heading: np.ndarray, v: np.ndarray,
                     people: np.ndarray, walls: np.ndarray, robot_radius: float,
                     person_radius: float, dt: float, max_jump: float = 1.0,
                     wall_substeps: int = 4) -> list[Contact]:
    """Every contact episode of a trajectory with people and walls, in time order (SPEC §7).

    People: between consecutive samples robot and person move linearly, so the first instant
    of overlap in an interval is found in closed form (:func:`_entry`); intervals in which the
    person jumps by more than ``max_jump`` (wrapping round the corridor, entering the scene) or
    is absent count at their samples only. Walls: the robot's disc against each segment at
    ``wall_substeps`` points per interval. An episode is a run of touching intervals per person
    or wall; its first instant gives the robot's speed and approach velocity
    (:attr:`Contact.at_fault`).

    Parameters
    ----------
    position : (T, 2) array
        Robot positions (m).
    heading, v : (T,) arrays
        Robot heading (rad) and signed forward speed (m/s).
    people : (T, N, 2) array
        Person positions (m), NaN where absent.
    walls : (K, 2, 2) array
        Wall segments.
    robot_radius, person_radius : float
        Body radii (m).
    dt : float
        Sample period (s).
    max_jump : float
        Largest displacement per interval (m) treated as continuous motion.
    wall_substeps : int
        Points per interval at which the walls are checked.
    """
    R = np.asarray(position, float).reshape(-1, 2)
    T = R.shape[0]
    h = np.asarray(heading, float).reshape(T)
    sp = np.asarray(v, float).reshape(T)
    P = np.asarray(people, float).reshape(T, -1, 2)
    out: list[Contact] = []
    c = robot_radius + person_radius
    if P.shape[1] and T:
        D = P - R[:, None, :]                                   # (T, N, 2) robot -> person
        if T > 1:
            D0, dD = D[:-1], D[1:] - D[:-1]
            jump = np.hypot(*(P[1:] - P[:-1]).transpose(2, 0, 1))
            cont = np.isfinite(jump) & (jump <= max_jump)
            s_in = np.where(cont, _entry(np.nan_to_num(D0), np.nan_to_num(dD),
                                         np.full(jump.shape, c)), np.nan)
            at_sample = np.hypot(D0[..., 0], D0[..., 1]) < c      # NaN compares False
            s_in = np.where(~cont & at_sample, 0.0, s_in)        # jumps: samples only
            last = np.hypot(D[-1, :, 0], D[-1, :, 1]) < c
            s_in = np.vstack([s_in, np.where(last, 0.0, np.nan)[None]])
        else:
            s_in = np.where(np.hypot(D[0, :, 0], D[0, :, 1]) < c, 0.0, np.nan)[None]
        touching = np.isfinite(s_in)                             # (T, N) per interval
        for j in range(P.shape[1]):
            for a, _ in _runs(touching[:, j]):
                s = float(s_in[a, j])
                k1 = min(a + 1, T - 1)
                Dj = D[a, j] + s * (D[k1, j] - D[a, j]) if np.all(np.isfinite(D[k1, j])) \
                    else D[a, j]
                vel = _robot_velocity(h, sp, a, s)
                n = float(np.hypot(*Dj))
                toward = float(vel @ (Dj / n)) if n > 0 else float(np.hypot(*vel))
                out.append(Contact("person", j, a, float(a * dt + s * dt), float(abs(
                    np.hypot(*vel))), toward))
    W = np.asarray(walls, float).reshape(-1, 2, 2)
    if W.shape[0] and T:
        m = max(1, int(wall_substeps))
        s_grid = np.arange(m) / m
        if T > 1:
            Rs = (R[:-1, None, :] + s_grid[None, :, None] * (R[1:] - R[:-1])[:, None, :])
            Rs = np.concatenate([Rs.reshape(-1, 2), R[-1:]])
        else:
            Rs = R
        g = wall_gaps(Rs, W, robot_radius)                       # (M, K)
        for w in range(W.shape[0]):
            for a, _ in _runs(g[:, w] < 0.0):
                k, s = divmod(a, m)
                s = s / m if k < T - 1 else 0.0
                k = min(k, T - 1)
                p = Rs[a]
                A, AB = W[w, 0], W[w, 1] - W[w, 0]
                t = float(np.clip((p - A) @ AB / max(AB @ AB, 1e-12), 0.0, 1.0))
                d = A + t * AB - p
                vel = _robot_velocity(h, sp, k, s)
                n = float(np.hypot(*d))
                toward = float(vel @ (d / n)) if n > 0 else float(np.hypot(*vel))
                out.append(Contact("wall", w, k, float((k + s) * dt),
                                   float(np.hypot(*vel)), toward))
    out.sort(key=lambda e: (e.time, e.kind, e.index))
    return out


def no_admissible_mask(position: np.ndarray, heading: np.ndarray, v: np.ndarray,
                       omega: np.ndarray, people: np.ndarray, walls: np.ndarray, robot,
                       person_radius: float, dt: float, n_v: int = 7, n_w: int = 15,
                       time_step: float = 0.1) -> np.ndarray:
    """Per sample: the dynamic window holds no admissible command (SPEC §7, reported apart).

    Fox et al. (1997): a command ``(v, w)`` reachable within one period (``v +- max_accel dt``,
    ``w +- max_alpha dt``, within the speed limits, reversing down to ``max_reverse``) is
    admissible when, after driving it for ``dt`` and braking at ``max_accel``, the robot comes
    to rest before its disc touches a body (people at their current positions) or a wall:
    ``|v| dt + v^2 / (2 max_accel) <= dist(v, w)`` along the constant-twist arc. The window is
    sampled ``n_v x n_w``; the arcs are followed every ``time_step`` s for ``dt + top speed /
    max_accel`` (long enough to cover every braking distance; the distance to a contact is
    taken at the last point before it, so the test errs on the side of "not admissible" by at
    most one step of arc). A sample at which every body and wall is farther than the largest
    braking distance of its window is admissible without rolling anything out. The same test
    for every planner, on the robot's state and the bodies around it; the last sample (no
    command follows it) is never counted.

    Parameters
    ----------
    position : (T, 2) array
        Robot positions (m).
    heading, v, omega : (T,) arrays
        Robot heading (rad), signed forward speed (m/s) and angular speed (rad/s).
    people : (T, N, 2) array
        Person positions (m), NaN where absent.
    walls : (K, 2, 2) array
        Wall segments.
    robot : RobotProfile
        Limits and radius (:class:`comet_opt.models.profiles.RobotProfile`).
    person_radius : float
        Body radius of a person (m).
    dt : float
        Control period (s).
    n_v, n_w : int
        Samples of the window in ``v`` and ``w``.
    time_step : float
        Step (s) along the arcs.
    """
    from comet_opt.planners.dwa import (
        calc_admissible,
        calc_free_distance,
        calc_people_gaps,
        calc_wall_gaps,
        predict_trajectories,
    )

    R = np.asarray(position, float).reshape(-1, 2)
    T = R.shape[0]
    P = np.asarray(people, float).reshape(T, -1, 2)
    W = np.asarray(walls, float).reshape(-1, 2, 2)
    top = max(robot.max_v, robot.max_reverse)
    horizon = dt + top / robot.max_accel
    times = time_step * np.arange(1, int(math.ceil(horizon / time_step)) + 1)
    contact = robot.radius + person_radius
    out = np.zeros(T, bool)
    wall_gap = wall_gaps(R, W, robot.radius).min(axis=1) if W.shape[0] else np.full(T, np.inf)
    for k in range(T - 1):
        vk, wk = float(v[k]), float(omega[k])
        v_lo = max(-robot.max_reverse, vk - robot.max_accel * dt)
        v_hi = max(v_lo, min(robot.max_v, vk + robot.max_accel * dt))
        top_k = max(abs(v_lo), abs(v_hi))
        reach = top_k * dt + top_k * top_k / (2.0 * robot.max_accel)   # longest braking
        d = np.hypot(P[k, :, 0] - R[k, 0], P[k, :, 1] - R[k, 1])
        close = np.isfinite(d) & (d < reach + contact)
        near_wall = wall_gap[k] < reach
        if not close.any() and not near_wall:
            continue                                    # nothing within reach: admissible
        w_lo = max(-robot.max_omega, wk - robot.max_alpha * dt)
        w_hi = max(w_lo, min(robot.max_omega, wk + robot.max_alpha * dt))
        Vg, Wg = np.meshgrid(np.linspace(v_lo, v_hi, n_v), np.linspace(w_lo, w_hi, n_w),
                             indexing="ij")
        V, Wc = Vg.ravel(), Wg.ravel()
        X, Y, _ = predict_trajectories(R[k, 0], R[k, 1], float(heading[k]), V, Wc, times)
        g = np.full(X.shape, np.inf)
        if close.any():
            g = calc_people_gaps(X, Y, P[k, close][None], contact).min(axis=2)
        if near_wall:
            g = np.minimum(g, calc_wall_gaps(X, Y, W, robot.radius))
        ok = calc_admissible(V, calc_free_distance(V, times, g), robot, dt)
        out[k] = not ok.any()
    return out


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
        present = np.all(np.isfinite(G), axis=2)                 # (T, n)
        count = present.sum(axis=1)
        with np.errstate(invalid="ignore"):
            c = np.nansum(np.where(present[..., None], G, 0.0), axis=1) / \
                np.maximum(count, 1)[:, None]                     # centroids (T, 2)
            spread = np.nanmax(np.where(present, np.hypot(*(G - c[:, None]).transpose(2, 0, 1)),
                                        -np.inf), axis=1)
        # only samples where the robot is within the members' circle can touch the hull
        near = (count >= 2) & (np.hypot(*(R - c).T) < spread + robot_radius)
        inside = np.zeros(R.shape[0], bool)
        for k in np.flatnonzero(near):
            pts = G[k][present[k]]
            hull = MultiPoint([tuple(p) for p in pts]).convex_hull
            inside[k] = hull.distance(Point(*R[k])) < robot_radius
        out[level] += len(_runs(inside))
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
    """All SPEC §7 metrics of one :class:`~comet_opt.simulation.Trajectory`, judged from the
    trajectory alone (the planner's own flags are not read).

    Deviation, freezing and smoothness are taken over the trial up to its end (arrival or
    time limit); the path length is the whole driven path over the start-goal distance.
    ``collision`` is any contact with a person or a wall; ``collision_at_fault`` a trial with
    at least one contact episode at fault; ``walk_ins`` the number of the others.
    """
    sc = tr.scenario
    d_goal = np.hypot(*(tr.position - sc.goal).T)
    at_goal = d_goal <= tr.goal_tolerance
    frozen = halted_mask(tr.v, at_goal, tr.dt, static_speed)
    contact = tr.robot_radius + tr.person_radius
    gap = min_gap(tr.position, tr.people_position, contact)
    episodes = contact_episodes(tr.position, tr.heading, tr.v, tr.people_position, sc.walls,
                                tr.robot_radius, tr.person_radius, tr.dt)
    people_hit = any(e.kind == "person" for e in episodes)
    wall_hit = any(e.kind == "wall" for e in episodes)
    robot = getattr(tr, "robot", None)
    no_adm = math.nan if robot is None else int(no_admissible_mask(
        tr.position, tr.heading, tr.v, tr.w, tr.people_position, sc.walls, robot,
        tr.person_radius, tr.dt).sum())
    reached = success(tr.t, tr.position, sc.goal, sc.time_limit, tr.goal_tolerance)
    levels = [(g.ids, g.level) for g in tr.groups if g.level]
    intr = group_intrusions(tr.position, tr.people_position, tr.people_ids, levels,
                            tr.robot_radius)
    ttg = time_to_goal(tr.t, tr.position, sc.goal, tr.goal_tolerance)
    row: dict[str, float | int | bool] = {
        "success": reached,
        "collision": bool(episodes),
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
        "collision_people": people_hit,
        "collision_wall": wall_hit,
        "collision_at_fault": any(e.at_fault for e in episodes),
        "walk_ins": sum(not e.at_fault for e in episodes),
        "no_admissible_steps": no_adm,
        "success_collision_free": bool(reached and not episodes),
        "crowd_overlap": crowd_overlap(tr.position, tr.people_position, tr.person_radius),
    }
    return row
