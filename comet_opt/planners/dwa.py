"""The Dynamic Window Approach (Fox, Burgard and Thrun 1997), vectorised with numpy.

Written in the style of PythonRobotics' ``dynamic_window_approach.py``: pure functions named
after what they compute, units in comments, and one small :class:`DWAPlanner` whose ``step``
chains them. Every candidate command ``(v, w)`` of the dynamic window is rolled out at once
(exact constant-twist arcs), and every person is predicted with constant velocity over the same
times, so one control step is a handful of array operations.

**Horizon.** The rollouts look as far ahead as the robot needs to stop or step aside before a
person it cannot stop: the braking time from top speed ``max_v / max_accel`` plus a
``reaction_time`` (:meth:`DWAConfig.horizon`: 3.83 s for the TurtleBot 2, whose 0.3 m/s^2 need
2.33 s to brake from 0.7 m/s; the former fixed 2 s did not even cover braking).

**Admissible** (Fox et al. 1997, Sec. 4.1; shared by every planner of the simulation through
:func:`calc_admissible` and :func:`window_admissible`): a candidate is admissible when the
robot, after driving it for one control period, can still brake to rest at ``max_accel``
before its disc touches a person's body (at the person's *current* position) or a wall::

    v dt + v^2 / (2 a_max) <= dist(v, w)

with ``dist(v, w)`` the arc length before the first contact and ``v`` the speed actually
driven this period towards the candidate (:func:`first_step`; the candidate itself when the
window spans one period). By default the window spans one control period; with
``DWAConfig.window_time`` it spans a fixed time whatever the control rate. DWA takes the
cheapest admissible candidate; only when no candidate is admissible does it report
``admissible=False`` (mode ``frozen``) and take the candidate whose smallest gap is largest.

**Cost** of a candidate, scored along its rollout against the constant-velocity people with the
functions of :mod:`comet_opt.planners.ttc` (:func:`~comet_opt.planners.ttc.calc_rollout_costs`,
so that DWA and the ``ttc`` planner differ in their candidates only)::

    progress_cost_gain (1 - progress / (max_v T)) + ttc_cost_gain / ttc
        + clearance_cost_gain (max(0, clearance_margin - clearance) / clearance_margin)^2
        + to_goal_cost_gain |heading error at the end| + speed_cost_gain (max_v - v) / max_v

* progress (m): the reduction of the distance to the goal (at the rollout's end, a rollout
  that reaches the goal counts by its arrival time), or the advance along the world direction
  a deviation layer asks for. The distance to the goal is the navigation function round the
  people standing and the walls (:mod:`comet_opt.planners.navigation`; Brock and Khatib's
  global DWA uses the same idea on a grid). It removes the local minimum that stopped the
  former DWA in front of a standing group: there, standing still was "conflict-free" and
  cheapest, while now it scores no progress and any arc round the group scores some;
* ttc (s): the time to the first predicted contact within the social margin (the contact
  margin for CoMet's relaxed group), ``inf`` when none within the horizon;
* clearance (m): the smallest predicted gap to a (not relaxed) person, a soft social term;
* walls enter the time to collision like people (a constant arc over the whole horizon often
  curls into a wall; the braking test keeps the robot off them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comet_opt.core.planning import Command, Observation, check_observation
from comet_opt.core.types import wrap_angle
from comet_opt.models.profiles import RobotProfile

from .base import BasePlanner, PlannerOptions
from .navigation import NavigationCache
from .ttc import (
    PredictedScene,
    TTCSettings,
    calc_goal_progress,
    calc_rollout_costs,
    calc_wall_gaps,
    person_radii,
    standing_navigation,
)
from .ttc import predict_people_along as predict_people  # one constant-velocity prediction

#: Speed (m/s) below which a person stands (SPEC §2's ``static_speed`` default).
STATIC_SPEED = 0.1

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
    predict_time : float or None
        Rollout horizon (s); None (default): :meth:`horizon`, derived from the robot's limits.
    reaction_time : float
        Added to the braking time ``max_v / max_accel`` for the derived horizon (s).
    min_predict_time : float
        Shortest derived horizon (s).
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
    ttc_cost_gain : float
        Weight of ``1 / ttc`` (s).
    clearance_cost_gain : float
        Weight of the squared clearance shortfall below ``clearance_margin``.
    social_margin : float
        Gap (m) beyond contact that the time to collision keeps from people standing still
        (CoMet's relaxed people get ``contact_margin`` instead): DWA does not squeeze between
        standing people.
    contact_margin : float
        The same gap (m) for walkers and relaxed people.
    clearance_margin : float
        Gap (m) below which the clearance cost starts.
    window_time : float or None
        Duration (s) of the dynamic window, independent of the control period **[choice]**:
        the candidates are the speeds reachable within ``max(window_time, dt)``
        (:meth:`window_span`), while the command returned each control period is the first
        step towards the chosen candidate, within that period's acceleration limits
        (``v +- max_accel dt``, ``w +- max_alpha dt``). None (default): one control period,
        as Fox et al. (1997). 1 s cut collisions at 30 people on the tuning seeds (0.28 ->
        0.18-0.24, ``docs/navigation.md``) but not at 50, made a spin in place "admissible"
        inside a closing ring of people, and DWA + CoMet then no longer halts in front of a
        wall of people it may not pass (it slides along it) and fails the ROS graph scenes.
    """

    predict_time: float | None = None
    reaction_time: float = 1.5
    min_predict_time: float = 2.0
    sim_dt: float = 0.2
    n_v: int = 7
    n_w: int = 15
    to_goal_cost_gain: float = 0.1
    progress_cost_gain: float = 2.0
    speed_cost_gain: float = 0.1
    ttc_cost_gain: float = 3.0
    clearance_cost_gain: float = 1.0
    social_margin: float = 0.25
    contact_margin: float = 0.05
    clearance_margin: float = 0.3
    window_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("sim_dt", "min_predict_time", "clearance_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"dwa.{name}: must be > 0")
        if self.predict_time is not None and not self.predict_time > 0:
            raise ValueError("dwa.predict_time: must be > 0 or None")
        if self.window_time is not None and not self.window_time > 0:
            raise ValueError("dwa.window_time: must be > 0 or None")
        for name in ("n_v", "n_w"):
            if int(getattr(self, name)) < 2:
                raise ValueError(f"dwa.{name}: must be an integer >= 2")
        for name in ("reaction_time", "to_goal_cost_gain", "progress_cost_gain",
                     "speed_cost_gain", "ttc_cost_gain", "clearance_cost_gain",
                     "social_margin", "contact_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"dwa.{name}: must be >= 0")

    def window_span(self, dt: float) -> float:
        """Duration (s) of the dynamic window at control period ``dt``:
        ``max(window_time, dt)`` (never narrower than what one period can reach), ``dt``
        when ``window_time`` is None."""
        return dt if self.window_time is None else max(self.window_time, dt)

    def horizon(self, limits) -> float:
        """Rollout horizon (s): ``predict_time``, or ``max(min_predict_time,
        max_v / max_accel + reaction_time)`` from the robot's limits."""
        if self.predict_time is not None:
            return float(self.predict_time)
        return max(self.min_predict_time,
                   float(limits.max_v) / float(limits.max_accel) + self.reaction_time)

    def rollout_times(self, limits) -> np.ndarray:
        """Rollout times ``t_k = k sim_dt``, ``k = 1..K``, ``K sim_dt >= horizon`` (s)."""
        k = max(1, int(math.ceil(self.horizon(limits) / self.sim_dt - 1e-9)))
        return self.sim_dt * np.arange(1, k + 1)

    @property
    def times(self) -> np.ndarray:
        """Rollout times for an explicit ``predict_time`` (s); see :meth:`rollout_times`."""
        if self.predict_time is None:
            raise ValueError("dwa.times: the horizon depends on the robot; use "
                             "rollout_times(limits)")
        return self.rollout_times(None)

    def scoring(self) -> TTCSettings:
        """The shared rollout scoring (:func:`~comet_opt.planners.ttc.calc_rollout_costs`)
        with DWA's weights and margins."""
        return TTCSettings(progress_weight=self.progress_cost_gain,
                           ttc_weight=self.ttc_cost_gain,
                           clearance_weight=self.clearance_cost_gain,
                           social_margin=self.social_margin,
                           contact_margin=self.contact_margin,
                           clearance_margin=self.clearance_margin,
                           walls_hard=False, fault_weight=0.0)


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


def calc_people_gaps(X: np.ndarray, Y: np.ndarray, predicted: np.ndarray,
                     contact: float | np.ndarray) -> np.ndarray:
    """Gap (m) between the robot and every predicted person at every rollout time.

    ``contact`` = robot radius + person radius (a number, or one per person, shape ``(N,)``).
    Returns shape ``(S, K, N)``.
    """
    dx = X[:, :, None] - predicted[None, :, :, 0]
    dy = Y[:, :, None] - predicted[None, :, :, 1]
    return np.sqrt(dx * dx + dy * dy) - contact


def calc_to_goal_cost(X: np.ndarray, Y: np.ndarray, TH: np.ndarray, goal: np.ndarray | None,
                      direction: float | None = None, navigation=None) -> np.ndarray:
    """Heading error (rad) at each rollout's end, shape ``(S,)``.

    Towards ``goal`` (the angle between the final heading and the line from the final position
    to the goal, as PythonRobotics; with a ``navigation`` function, its steepest descent there
    instead, the way round standing people), or towards a fixed world ``direction`` (rad) when
    given: that is how a deviation angle steers DWA (:mod:`comet_opt.planners.steering`).
    """
    th_end = TH[:, -1]
    if direction is not None:
        return np.abs(wrap_angle(th_end - direction))
    xe, ye = X[:, -1], Y[:, -1]
    if navigation is not None:
        h = 0.05                                        # finite-difference step (m)
        gx = navigation(xe + h, ye) - navigation(xe - h, ye)
        gy = navigation(xe, ye + h) - navigation(xe, ye - h)
        ang = np.arctan2(-gy, -gx)
    else:
        ang = np.arctan2(goal[1] - ye, goal[0] - xe)
    return np.abs(wrap_angle(th_end - ang))


def calc_progress(X: np.ndarray, Y: np.ndarray, x0: np.ndarray, goal: np.ndarray | None,
                  direction: float | None = None) -> np.ndarray:
    """Progress (m) of each rollout, shape ``(S,)``: the distance to ``goal`` from ``x0``
    minus the smallest distance along the rollout, or the advance along the world
    ``direction`` (rad) when given (:func:`comet_opt.planners.ttc.calc_goal_progress`)."""
    return calc_goal_progress(X, Y, float(x0[0]), float(x0[1]),
                              None if goal is None else np.asarray(goal, float), direction)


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
    times = config.rollout_times(limits)
    X, Y, _ = predict_trajectories(r.position[0], r.position[1], r.heading, V, W, times)
    return bool(calc_admissible(_step_speeds(V, obs, limits), calc_free_distance(
        V, times, _static_gaps(X, Y, obs, limits, person_radius, config.sim_dt)), limits,
        obs.dt).any())


def _step_speeds(V: np.ndarray, obs: Observation, limits: RobotProfile) -> np.ndarray:
    """Speeds (m/s) the robot actually drives this period towards each candidate ``V``
    (:func:`first_step`): admissibility brakes from these, not from the candidates (equal
    when the window spans one period)."""
    v_lo, v_hi, _, _ = calc_dynamic_window(obs.v, obs.omega, limits, obs.dt)
    return np.clip(V, v_lo, v_hi)


def _static_gaps(X: np.ndarray, Y: np.ndarray, obs: Observation, limits: RobotProfile,
                 person_radius: float, step: float) -> np.ndarray:
    """Smallest gap (m) to bodies at their current positions and to walls, ``(S, K)``, for
    the braking test (:func:`calc_admissible`) of rollouts sampled every ``step`` (s).

    Bodies and walls farther than the longest braking distance plus one rollout step from the
    robot are left out: the free distance to them exceeds what any candidate needs, so the
    test's answer is the same (the free distance itself may differ; it is used only there).
    """
    g = np.full(X.shape, np.inf)
    x0 = np.asarray(obs.robot.position, float)
    top = max(limits.max_v, limits.max_reverse)
    reach = top * obs.dt + top * top / (2.0 * limits.max_accel) + top * step + 1e-6
    if obs.people:
        P = np.array([p.position for p in obs.people])
        contact = limits.radius + person_radii(obs.people, person_radius)
        near = np.hypot(P[:, 0] - x0[0], P[:, 1] - x0[1]) - contact < reach
        if near.any():
            g = calc_people_gaps(X, Y, P[near][None], contact[near]).min(axis=2)
    if obs.walls.size:
        W = np.asarray(obs.walls, float).reshape(-1, 2, 2)
        here = (np.array([[x0[0]]]), np.array([[x0[1]]]))
        keep = [k for k in range(W.shape[0])
                if calc_wall_gaps(*here, W[k:k + 1], limits.radius)[0, 0] < reach]
        if keep:
            g = np.minimum(g, calc_wall_gaps(X, Y, W[keep], limits.radius))
    return g


def dwa_control(obs: Observation, limits: RobotProfile, config: DWAConfig,
                person_radius: float = 0.3, direction: float | None = None,
                relaxed_ids: frozenset[int] = frozenset(), speed_cap: float | None = None,
                navigation=None) -> tuple[Command, dict]:
    """One DWA step: the cheapest admissible ``(v, w)`` of the dynamic window.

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
    navigation : callable, optional
        ``navigation(X, Y)``: path length to the goal (m) round the people standing and the
        walls (:mod:`comet_opt.planners.navigation`, :class:`DWAPlanner` keeps one); the
        straight line when None.

    Returns
    -------
    (Command, dict)
        The command (``admissible=False`` when braking because nothing is admissible; mode
        ``evade`` when every admissible candidate meets someone within the horizon) and
        diagnostics: ``admissible`` (count), ``conflict_free`` (admissible candidates with no
        predicted contact within the social margin), ``candidates``, ``ttc`` (s) of the
        chosen one and ``horizon`` (s).
    """
    r = obs.robot
    window = calc_dynamic_window(obs.v, obs.omega, limits, config.window_span(obs.dt))
    if speed_cap is not None:
        cap = max(window[0], min(window[1], speed_cap))
        window = (window[0], cap, window[2], window[3])
    V, W = sample_window(window, config.n_v, config.n_w)
    times = config.rollout_times(limits)
    x0, y0 = float(r.position[0]), float(r.position[1])
    X, Y, TH = predict_trajectories(x0, y0, r.heading, V, W, times)
    ok = calc_admissible(_step_speeds(V, obs, limits), calc_free_distance(V, times, _static_gaps(
        X, Y, obs, limits, person_radius, config.sim_dt)), limits, obs.dt)
    # score along the rollout from t = 0 with the shared functions (module docstring)
    n = len(obs.people)
    t0 = np.concatenate([[0.0], times])
    X0 = np.concatenate([np.full((V.size, 1), x0), X], axis=1)
    Y0 = np.concatenate([np.full((V.size, 1), y0), Y], axis=1)
    scene = PredictedScene.build(
        np.array([p.position for p in obs.people]).reshape(n, 2),
        np.array([p.velocity for p in obs.people]).reshape(n, 2),
        person_radii(obs.people, person_radius), limits.radius, obs.walls, t0,
        np.array([p.id in relaxed_ids for p in obs.people], bool))
    goal = np.asarray(r.goal, float)
    cost, ttc, clearance, wall_ok = calc_rollout_costs(
        X0, Y0, x0, y0, goal, direction, t0, scene, limits.max_v, float(times[-1]),
        config.scoring(), navigation)
    safe = ok & np.isinf(ttc)
    info = {"admissible": int(ok.sum()), "conflict_free": int(safe.sum()),
            "candidates": int(ok.size), "horizon": float(times[-1])}
    if not ok.any():
        # Nothing admissible (a freeze): people here do not stop for a halted robot, so take
        # the candidate that stays clear of people and walls longest (then: keeps the largest
        # gap, then: is slowest), an evasive move, and report the freeze.
        score = (np.where(np.isfinite(ttc), ttc, 1e3)
                 + np.minimum(clearance, config.clearance_margin) - 1e-3 * V)
        best = int(np.argmax(score))
        v_cmd, w_cmd = first_step(V[best], W[best], obs.v, obs.omega, limits, obs.dt)
        info["ttc"] = float(ttc[best])
        return Command(v_cmd, w_cmd, admissible=False, mode="frozen"), info
    cost = (cost + config.to_goal_cost_gain * calc_to_goal_cost(X, Y, TH, goal, direction,
                                                                navigation)
            + config.speed_cost_gain * (limits.max_v - V) / limits.max_v)
    cost = np.where(ok, cost, np.inf)
    best = int(np.argmin(cost))
    mode = "" if safe.any() else "evade"
    info["ttc"] = float(ttc[best])
    v_cmd, w_cmd = first_step(V[best], W[best], obs.v, obs.omega, limits, obs.dt)
    return Command(v_cmd, w_cmd, mode=mode), info


@dataclass(frozen=True)
class DWAOptions(PlannerOptions):
    """Options of the ``dwa`` planner: the DWA settings (:class:`DWAConfig`)."""

    dwa: DWAConfig = DWAConfig()


class DWAPlanner(BasePlanner):
    """Plain DWA towards the goal (the baseline of the paper's Table III).

    Keeps the navigation function round the people standing
    (:func:`~comet_opt.planners.ttc.standing_navigation`, recomputed when they change) and the
    last step's diagnostics (:attr:`last_info`). :meth:`control` is the interface of a base
    planner under a deviation layer (:mod:`comet_opt.planners.steering`).
    """

    Options = DWAOptions
    name = "dwa"

    def __init__(self, context, options: DWAOptions | None = None) -> None:
        super().__init__(context, options)
        self.navigation = NavigationCache()
        self.last_info: dict = {}

    def control(self, observation: Observation, direction: float | None = None,
                relaxed_ids: frozenset[int] = frozenset(),
                speed_cap: float | None = None) -> Command:
        """One DWA step, optionally steered: towards the world ``direction`` (rad), the
        social margin dropped for ``relaxed_ids``, the speed at most ``speed_cap`` (m/s)."""
        config = self.options.dwa
        radius = self.context.person_radius
        nf = standing_navigation(observation, self.navigation, self.robot.radius, radius,
                                 config.social_margin, 0.0, STATIC_SPEED, relaxed_ids)
        cmd, self.last_info = dwa_control(observation, self.robot, config, radius, direction,
                                          relaxed_ids, speed_cap, nf)
        return cmd

    def step(self, observation: Observation) -> Command:
        cmd = self.control(check_observation(observation))
        return Command(cmd.v, cmd.omega, cmd.admissible, cmd.mode or "free")
