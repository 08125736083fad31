"""The Dynamic Window Approach (Fox, Burgard and Thrun 1997), vectorised with numpy.

Written in the style of PythonRobotics' ``dynamic_window_approach.py``: pure functions named
after what they compute, units in comments, and one small :class:`DWAPlanner` whose ``step``
chains them. Every candidate command ``(v, w)`` of the dynamic window is rolled out at once
(exact constant-twist arcs), and every person is predicted with constant velocity over the same
times, so one control step is a handful of array operations (about 0.3-1 ms for 105 candidates,
10 prediction steps and 40 people).

**Admissible** (Fox et al. 1997, Sec. 4.1; the definition of a freeze, SPEC §7, shared by every
planner of the simulation through :func:`calc_admissible`): a candidate is admissible when the
robot, after driving it for one control period, can still brake to rest at ``max_accel``
before its disc touches a person's body (at the person's *current* position) or a wall::

    v dt + v^2 / (2 a_max) <= dist(v, w)

with ``dist(v, w)`` the arc length before the first contact and ``v`` the speed actually
driven this period towards the candidate (:func:`first_step`; the candidate itself when the
window spans one period). By default the window spans one control period; with
``DWAConfig.window_time`` it spans a fixed time whatever the control rate.
People are moving, so a velocity
that the classic rule admits can still meet someone later; that is what the *predicted*
check is for, and it is a preference, not admissibility: a candidate is **conflict-free** when
along its ``predict_time`` rollout it keeps the social margin to every constant-velocity
predicted person (the margin shrinks to the current gap for someone already closer). DWA takes
the cheapest conflict-free admissible candidate; when none is conflict-free (a person walking
at the robot, whom a non-reacting crowd never stops) it takes the admissible candidate with the
smallest predicted margin violation (mode ``evade``). Only when no candidate is admissible does
the planner report ``admissible=False`` (a freeze) and take the candidate whose smallest gap is
largest. Calling every predicted conflict "inadmissible" instead made DWA "freeze" whenever
anyone walked towards it or overtook it, which is not what the paper's freezing rate counts
(the robot halting).

Cost of a candidate: ``to_goal_cost_gain`` x heading error at the rollout's end (towards the
goal, or a world direction given by a deviation method) + ``progress_cost_gain`` x
``1 - progress / (max_v T)`` (progress = reduction of the distance to the goal, or the advance
along the direction, over the rollout; without it a DWA whose goal term is a heading only
stops in front of any obstacle straight ahead: standing still keeps the heading error 0) +
``speed_cost_gain`` x ``(max_v - v) / max_v`` + ``obstacle_cost_gain / (gap + 0.1 m)`` for the
smallest predicted gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comet_opt.core.planning import Command, Observation, check_observation
from comet_opt.core.types import wrap_angle
from comet_opt.models.profiles import RobotProfile

from .base import BasePlanner, PlannerOptions

__all__ = ["DWAConfig", "DWAPlanner", "calc_dynamic_window", "first_step",
           "sample_window",
           "predict_trajectories", "predict_people", "calc_people_gaps", "calc_wall_gaps",
           "calc_to_goal_cost", "calc_progress", "calc_free_distance", "calc_admissible",
           "window_admissible", "dwa_control", "person_radii", "DWAOptions"]


@dataclass(frozen=True)
class DWAConfig:
    """DWA settings (SI units).

    Attributes
    ----------
    predict_time : float
        Rollout horizon (s).
    sim_dt : float
        Rollout step (s).
    n_v, n_w : int
        Samples of ``v`` and ``w`` across the dynamic window (>= 2 each).
    to_goal_cost_gain : float
        Weight of the heading error at the rollout's end (per rad).
    progress_cost_gain : float
        Weight of ``1 - progress / (max_v predict_time)`` (module docstring).
    speed_cost_gain : float
        Weight of ``(max_v - v) / max_v``.
    obstacle_cost_gain : float
        Weight of ``1 / (gap + 0.1 m)`` for the smallest gap along the rollout.
    social_margin : float
        Gap (m) the robot prefers to keep to people beyond contact (0 = bodies may touch).
    window_time : float or None
        Duration (s) of the dynamic window, independent of the control period **[choice]**:
        the candidates are the speeds reachable within ``max(window_time, dt)``
        (:meth:`window_span`), while the command returned each control period is the first
        step towards the chosen candidate, within that period's acceleration limits
        (``v +- max_accel dt``, ``w +- max_alpha dt``). None (default): one control period,
        as Fox et al. (1997). It is not the default because widening the window at 20 Hz
        did not remove the stall in front of a standing group with SPEC's constants and
        changed the ROS node's path past a low-cohesion pair (docs/evaluation.md).
    """

    predict_time: float = 2.0
    sim_dt: float = 0.2
    n_v: int = 7
    n_w: int = 15
    to_goal_cost_gain: float = 0.2
    progress_cost_gain: float = 2.0
    speed_cost_gain: float = 0.3
    obstacle_cost_gain: float = 0.08
    social_margin: float = 0.25
    window_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("predict_time", "sim_dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"dwa.{name}: must be > 0")
        if self.window_time is not None and not self.window_time > 0:
            raise ValueError("dwa.window_time: must be > 0 or None")
        for name in ("n_v", "n_w"):
            if int(getattr(self, name)) < 2:
                raise ValueError(f"dwa.{name}: must be an integer >= 2")
        for name in ("to_goal_cost_gain", "progress_cost_gain", "speed_cost_gain",
                     "obstacle_cost_gain", "social_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"dwa.{name}: must be >= 0")

    def window_span(self, dt: float) -> float:
        """Duration (s) of the dynamic window at control period ``dt``:
        ``max(window_time, dt)`` (never narrower than what one period can reach), ``dt``
        when ``window_time`` is None."""
        return dt if self.window_time is None else max(self.window_time, dt)

    @property
    def times(self) -> np.ndarray:
        """Rollout times ``t_k = k sim_dt``, ``k = 1..K`` (s)."""
        k = max(1, int(round(self.predict_time / self.sim_dt)))
        return self.sim_dt * np.arange(1, k + 1)


def calc_dynamic_window(v: float, w: float, limits: RobotProfile, dt: float
                        ) -> tuple[float, float, float, float]:
    """Speeds reachable within the time ``dt``: ``(v_lo, v_hi, w_lo, w_hi)``.

    ``v`` (m/s) and ``w`` (rad/s) are the current speeds, ``dt`` (s) the window's duration
    (:meth:`DWAConfig.window_span` for the candidates, the control period for the command
    sent); the window is the intersection of the speed limits and ``v +- a_max dt``,
    ``w +- alpha_max dt``.
    """
    v_lo = max(0.0, v - limits.max_accel * dt)          # DWA drives forwards only
    v_hi = min(limits.max_v, v + limits.max_accel * dt)
    w_lo = max(-limits.max_omega, w - limits.max_alpha * dt)
    w_hi = min(limits.max_omega, w + limits.max_alpha * dt)
    return v_lo, max(v_lo, v_hi), w_lo, max(w_lo, w_hi)


def first_step(v_target: float, w_target: float, v: float, w: float, limits: RobotProfile,
               dt: float) -> tuple[float, float]:
    """The command for this control period towards the candidate ``(v_target, w_target)``.

    The candidate clipped to the one-period window :func:`calc_dynamic_window` ``(v, w, dt)``,
    so every command DWA returns is reachable within the period whatever
    :attr:`DWAConfig.window_time` is (the identity when the candidate is already inside).
    """
    v_lo, v_hi, w_lo, w_hi = calc_dynamic_window(v, w, limits, dt)
    return float(min(max(v_target, v_lo), v_hi)), float(min(max(w_target, w_lo), w_hi))


def sample_window(window: tuple[float, float, float, float], n_v: int, n_w: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A regular ``n_v x n_w`` grid over the window, always containing ``w = 0`` if inside.

    Returns the flattened candidate speeds ``V`` (m/s) and ``W`` (rad/s), shape ``(S,)``.
    """
    v_lo, v_hi, w_lo, w_hi = window
    vs = np.linspace(v_lo, v_hi, n_v)
    ws = np.linspace(w_lo, w_hi, n_w)
    if w_lo < 0.0 < w_hi:
        ws = np.unique(np.append(ws, 0.0))
    V, W = np.meshgrid(vs, ws, indexing="ij")
    return V.ravel(), W.ravel()


def predict_trajectories(x: float, y: float, theta: float, V: np.ndarray, W: np.ndarray,
                         times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact unicycle arcs under constant ``(v, w)``: positions (m) and headings (rad).

    ``x(t) = x0 + v/w (sin(theta0 + w t) - sin theta0)`` and
    ``y(t) = y0 - v/w (cos(theta0 + w t) - cos theta0)``, the straight line when ``w = 0``.
    Returns ``X, Y, TH`` of shape ``(S, K)`` for ``S`` candidates and ``K`` times.
    """
    V = np.asarray(V, float)[:, None]
    W = np.asarray(W, float)[:, None]
    t = np.asarray(times, float)[None, :]
    TH = theta + W * t
    small = np.abs(W) < 1e-9
    Ws = np.where(small, 1.0, W)
    X = np.where(small, x + V * t * math.cos(theta),
                 x + V / Ws * (np.sin(TH) - math.sin(theta)))
    Y = np.where(small, y + V * t * math.sin(theta),
                 y - V / Ws * (np.cos(TH) - math.cos(theta)))
    return X, Y, TH


def predict_people(positions: np.ndarray, velocities: np.ndarray, times: np.ndarray
                   ) -> np.ndarray:
    """Constant-velocity prediction ``p_i + v_i t_k``, shape ``(K, N, 2)`` (m)."""
    P = np.asarray(positions, float).reshape(-1, 2)
    Vp = np.asarray(velocities, float).reshape(-1, 2)
    return P[None] + Vp[None] * np.asarray(times, float)[:, None, None]


def person_radii(people, default: float) -> np.ndarray:
    """Body radius (m) of each person: their own, else ``default``; shape ``(N,)``."""
    return np.array([default if p.radius is None else p.radius for p in people], float)


def calc_people_gaps(X: np.ndarray, Y: np.ndarray, predicted: np.ndarray,
                     contact: float | np.ndarray) -> np.ndarray:
    """Gap (m) between the robot and every predicted person at every rollout time.

    ``contact`` = robot radius + person radius (a number, or one per person, shape ``(N,)``).
    Returns shape ``(S, K, N)``.
    """
    dx = X[:, :, None] - predicted[None, :, :, 0]
    dy = Y[:, :, None] - predicted[None, :, :, 1]
    return np.sqrt(dx * dx + dy * dy) - contact


def calc_wall_gaps(X: np.ndarray, Y: np.ndarray, walls: np.ndarray, radius: float
                   ) -> np.ndarray:
    """Smallest gap (m) between the robot disc and any wall segment, shape ``(S, K)``."""
    walls = np.asarray(walls, float).reshape(-1, 2, 2)
    if walls.shape[0] == 0:
        return np.full(X.shape, np.inf)
    A = walls[:, 0]                                    # (M, 2)
    AB = walls[:, 1] - A
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-12)
    px = X[..., None] - A[:, 0]
    py = Y[..., None] - A[:, 1]
    s = np.clip((px * AB[:, 0] + py * AB[:, 1]) / L2, 0.0, 1.0)
    dx = px - s * AB[:, 0]
    dy = py - s * AB[:, 1]
    return np.sqrt(dx * dx + dy * dy).min(axis=-1) - radius


def calc_to_goal_cost(X: np.ndarray, Y: np.ndarray, TH: np.ndarray, goal: np.ndarray | None,
                      direction: float | None = None) -> np.ndarray:
    """Heading error (rad) at each rollout's end, shape ``(S,)``.

    Towards ``goal`` (the angle between the final heading and the line from the final position
    to the goal, as PythonRobotics), or towards a fixed world ``direction`` (rad) when given:
    that is how a deviation angle steers DWA (:mod:`comet_opt.planners.deviation`).
    """
    th_end = TH[:, -1]
    if direction is not None:
        return np.abs(wrap_angle(th_end - direction))
    ang = np.arctan2(goal[1] - Y[:, -1], goal[0] - X[:, -1])
    return np.abs(wrap_angle(th_end - ang))


def calc_progress(X: np.ndarray, Y: np.ndarray, x0: np.ndarray, goal: np.ndarray | None,
                  direction: float | None = None) -> np.ndarray:
    """Progress (m) of each rollout, shape ``(S,)``: the reduction of the distance to
    ``goal`` from ``x0`` to the rollout's end, or the advance along the world ``direction``
    (rad) when given."""
    if direction is not None:
        return (X[:, -1] - x0[0]) * math.cos(direction) + (Y[:, -1] - x0[1]) * math.sin(direction)
    d0 = float(np.hypot(*(np.asarray(goal, float) - x0)))
    return d0 - np.hypot(goal[0] - X[:, -1], goal[1] - Y[:, -1])


def calc_free_distance(V: np.ndarray, times: np.ndarray, contact_gaps: np.ndarray
                       ) -> np.ndarray:
    """Arc length (m) each rollout drives before its first contact, shape ``(S,)``.

    ``contact_gaps`` (shape ``(S, K)``) is the smallest gap to any static obstacle (bodies at
    their current positions, walls) at each rollout time ``times[k]``; the distance is taken
    at the last sample before the first negative gap (conservative), ``inf`` when the rollout
    never touches anything.
    """
    hit = contact_gaps < 0.0
    first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1)
    t_prev = np.where(first > 0, times[np.maximum(first - 1, 0)], 0.0)
    return np.where(first < 0, np.inf, np.abs(V) * t_prev)


def calc_admissible(V: np.ndarray, free_distance: np.ndarray, limits: RobotProfile,
                    dt: float) -> np.ndarray:
    """Fox et al.'s admissible velocities: ``v dt + v^2 / (2 a_max) <= dist(v, w)``.

    The robot drives the command for one control period ``dt`` and then brakes at the
    profile's ``max_accel``; it must come to rest before the first contact
    (:func:`calc_free_distance`). Shape ``(S,)`` bool.
    """
    V = np.abs(np.asarray(V, float))
    return V * dt + V * V / (2.0 * limits.max_accel) <= free_distance + 1e-12


def window_admissible(obs: Observation, limits: RobotProfile, config: DWAConfig | None = None,
                      person_radius: float = 0.3) -> bool:
    """True when some command of the dynamic window is admissible (:func:`calc_admissible`).

    The freeze test of SPEC §7 that every planner of the simulation shares: planners that do
    not sample the window themselves (the MPC) report it through this function.
    """
    config = DWAConfig() if config is None else config
    r = obs.robot
    V, W = sample_window(calc_dynamic_window(obs.v, obs.omega, limits,
                                             config.window_span(obs.dt)), config.n_v,
                         config.n_w)
    X, Y, _ = predict_trajectories(r.position[0], r.position[1], r.heading, V, W, config.times)
    return bool(calc_admissible(_step_speeds(V, obs, limits), calc_free_distance(
        V, config.times, _static_gaps(X, Y, obs, limits, person_radius)), limits,
        obs.dt).any())


def _step_speeds(V: np.ndarray, obs: Observation, limits: RobotProfile) -> np.ndarray:
    """Speeds (m/s) the robot actually drives this period towards each candidate ``V``
    (:func:`first_step`): admissibility brakes from these, not from the candidates (equal
    when the window spans one period)."""
    v_lo, v_hi, _, _ = calc_dynamic_window(obs.v, obs.omega, limits, obs.dt)
    return np.clip(V, v_lo, v_hi)


def _static_gaps(X: np.ndarray, Y: np.ndarray, obs: Observation, limits: RobotProfile,
                 person_radius: float) -> np.ndarray:
    """Smallest gap (m) to bodies at their current positions and to walls, ``(S, K)``."""
    g = np.full(X.shape, np.inf)
    if obs.people:
        P = np.array([p.position for p in obs.people])
        contact = limits.radius + person_radii(obs.people, person_radius)
        g = calc_people_gaps(X, Y, P[None], contact).min(axis=2)
    if obs.walls.size:
        g = np.minimum(g, calc_wall_gaps(X, Y, obs.walls, limits.radius))
    return g


def dwa_control(obs: Observation, limits: RobotProfile, config: DWAConfig,
                person_radius: float = 0.3, direction: float | None = None,
                relaxed_ids: frozenset[int] = frozenset(), speed_cap: float | None = None
                ) -> tuple[Command, dict]:
    """One DWA step: the best admissible ``(v, w)`` of the dynamic window.

    The window spans :meth:`DWAConfig.window_span` ``(obs.dt)``; the returned command is
    :func:`first_step` towards the best candidate (within one period's acceleration limits).

    Parameters
    ----------
    obs : Observation
        The robot, people and walls.
    limits : RobotProfile
        Speed/acceleration limits and radius.
    config : DWAConfig
        Sampling, horizon and cost weights.
    person_radius : float
        Body radius of a person (m).
    direction : float, optional
        A world direction (rad) to head for instead of the goal.
    relaxed_ids : frozenset of int
        People for whom the social margin and the clearance cost are dropped (only contact is
        avoided): CoMet's fallback group, which the robot is allowed to pass through.
    speed_cap : float, optional
        An upper bound on ``v`` this step (m/s).

    Returns
    -------
    (Command, dict)
        The command (``admissible=False`` when braking because nothing is admissible) and
        diagnostics (number of admissible candidates, best cost terms).
    """
    r = obs.robot
    window = calc_dynamic_window(obs.v, obs.omega, limits, config.window_span(obs.dt))
    if speed_cap is not None:
        cap = max(window[0], min(window[1], speed_cap))
        window = (window[0], cap, window[2], window[3])
    V, W = sample_window(window, config.n_v, config.n_w)
    times = config.times
    X, Y, TH = predict_trajectories(r.position[0], r.position[1], r.heading, V, W, times)
    ok = calc_admissible(_step_speeds(V, obs, limits), calc_free_distance(V, times, _static_gaps(
        X, Y, obs, limits, person_radius)), limits, obs.dt)
    violation = np.zeros(V.shape)               # predicted social-margin violation (m)
    clearance = np.full(V.shape, np.inf)
    if obs.people:
        P = np.array([p.position for p in obs.people])
        Vp = np.array([p.velocity for p in obs.people])
        contact = limits.radius + person_radii(obs.people, person_radius)      # (N,)
        gaps = calc_people_gaps(X, Y, predict_people(P, Vp, times), contact)    # (S, K, N)
        now = np.hypot(*(P - r.position).T) - contact                          # (N,)
        margin = np.full(len(obs.people), config.social_margin)
        relaxed = np.array([p.id in relaxed_ids for p in obs.people], bool)
        margin[relaxed] = 0.0
        margin = np.minimum(margin, np.maximum(now, 0.0))
        min_gap = gaps.min(axis=1)                                             # (S, N)
        violation = np.maximum(margin[None, :] - min_gap, 0.0).max(axis=1)
        if not relaxed.all():           # relaxed people: contact only, no clearance cost
            clearance = np.minimum(clearance, min_gap[:, ~relaxed].min(axis=1))
    if obs.walls.size:
        clearance = np.minimum(clearance, calc_wall_gaps(X, Y, obs.walls,
                                                         limits.radius).min(axis=1))
    safe = ok & (violation <= 0.0)
    info = {"admissible": int(ok.sum()), "conflict_free": int(safe.sum()),
            "candidates": int(ok.size)}
    if not ok.any():
        # Nothing admissible (a freeze): people here do not stop for a halted robot, so take
        # the candidate whose worst gap is largest (an evasive move), and report the freeze.
        best = int(np.argmax(np.where(np.isfinite(clearance), clearance, 1e9) - 1e-3 * V))
        v_cmd, w_cmd = first_step(V[best], W[best], obs.v, obs.omega, limits, obs.dt)
        return Command(v_cmd, w_cmd, admissible=False, mode="frozen"), info
    goal_cost = calc_to_goal_cost(X, Y, TH, r.goal, direction)
    progress = calc_progress(X, Y, r.position, r.goal, direction)
    progress_cost = 1.0 - progress / (limits.max_v * float(times[-1]))
    speed_cost = (limits.max_v - V) / limits.max_v
    obstacle_cost = 1.0 / (np.maximum(clearance, 0.0) + 0.1)
    cost = (config.to_goal_cost_gain * goal_cost + config.progress_cost_gain * progress_cost
            + config.speed_cost_gain * speed_cost + config.obstacle_cost_gain * obstacle_cost)
    # Near the goal, slow down so the robot stops on it rather than orbiting (2 s of travel).
    dist = float(np.hypot(*(r.goal - r.position)))
    if dist < limits.max_v * 2.0:
        cost += config.speed_cost_gain * np.abs(V - dist / 2.0) / limits.max_v * 2.0
    mode = ""
    if safe.any():
        cost = np.where(safe, cost, np.inf)
    else:                               # every admissible candidate meets someone: evade
        mode = "evade"
        cost = np.where(ok, cost + 1e3 * violation, np.inf)
    best = int(np.argmin(cost))
    v_cmd, w_cmd = first_step(V[best], W[best], obs.v, obs.omega, limits, obs.dt)
    return Command(v_cmd, w_cmd, mode=mode), info


@dataclass(frozen=True)
class DWAOptions(PlannerOptions):
    """Options of the ``dwa`` planner: the DWA settings (:class:`DWAConfig`)."""

    dwa: DWAConfig = DWAConfig()


class DWAPlanner(BasePlanner):
    """Plain DWA towards the goal (the baseline of the paper's Table III)."""

    Options = DWAOptions
    name = "dwa"

    def control(self, observation: Observation, direction: float | None = None,
                relaxed_ids: frozenset[int] = frozenset(),
                speed_cap: float | None = None) -> Command:
        """One DWA step, optionally steered (the interface of a base planner under a
        deviation layer, :mod:`comet_opt.planners.steering`)."""
        cmd, _ = dwa_control(observation, self.robot, self.options.dwa,
                             self.context.person_radius, direction, relaxed_ids, speed_cap)
        return cmd

    def step(self, observation: Observation) -> Command:
        cmd = self.control(check_observation(observation))
        return Command(cmd.v, cmd.omega, cmd.admissible, cmd.mode or "free")
