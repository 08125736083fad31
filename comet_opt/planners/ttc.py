"""A time-to-collision velocity sampler: the strong base planner under CoMet and Frozone.

Each control step the planner tries a fan of **targets** ``(psi, u)``: a world heading ``psi``
(rad) and a cruise speed ``u`` (m/s), ``n_headings`` headings round the circle times the
``speed_fractions`` of the top speed (504 targets by default, with the current heading, three
backing targets and the previous step's target 515), and the fan again at a third, two thirds
and all of the top speed braking to a stop after ``stop_times`` (1 s): step aside, then let
the walkers pass (219 more, 734 in all). Every target is *tracked* over
the horizon the way the robot would drive it (:func:`track_targets`): a heading controller
turns towards ``psi`` within the profile's angular speed and acceleration while the speed ramps
towards ``u cos(heading error)`` within its linear acceleration, integrated with constant
accelerations per step as the simulator does. Unlike a dynamic window of constant ``(v, w)``
arcs, which over several seconds curl into circles, a tracked target is a turn followed by a
straight run at a chosen speed (or a stop), and the fan reaches every place the robot could be
after the horizon.

People are predicted at constant velocity (nothing else is known about the crowd), those the
sensor sees (the simulator passes the people within its 7 m range), except that nobody walks
through a wall: a predicted path that meets one turns off it at the same speed, a known group
all together (``predict_walls``, :func:`predict_people_along`). For every rollout the planner
measures (:func:`calc_rollout_costs`)

* the **time to collision** ``ttc`` (s): the first time the robot's disc comes within a margin
  of a predicted person's disc (``contact_margin`` 5 cm for people walking, who do not react
  to the robot and against whom a wider margin only made every rollout "collide" in a dense
  crowd; ``social_margin`` from people standing still, so that the robot does not squeeze
  between them unless CoMet relaxes them), ``inf`` when that does not happen within the
  horizon. Someone already closer than the margin counts from the current gap, so that
  moving away is still rewarded;
* the **clearance** (m): the smallest predicted gap to a person who is not relaxed (people of
  CoMet's fallback group, ``relaxed``, count for the time to collision only);
* the **progress** (m): the reduction of the distance to the goal (at the rollout's end; a
  rollout that arrives counts by its arrival time, and nothing after it counts),
  the distance being a navigation function round the people standing and the walls
  (:mod:`comet_opt.planners.navigation`: without it a robot with a short horizon stalls in
  front of a standing group); or the advance along a world ``direction`` when a deviation
  layer steers the planner;
* the **time to an at-fault contact** ``t_fault`` (s): the first predicted contact at which the
  robot drives into the person (faster than ``fault_speed``, with a velocity component towards
  them; SPEC §7), ``inf`` when none;
* the **wall gap** (m): walls are hard: a rollout whose disc comes within ``wall_margin`` of a
  wall is discarded (only when every rollout does is the one keeping farthest from the walls
  taken);

and takes the rollout of least (:func:`calc_costs`) ::

    progress_weight (1 - progress / (max_v T)) + ttc_weight / ttc + fault_weight / t_fault
        + clearance_weight (max(0, clearance_margin - clearance) / clearance_margin)^2

The previous step's chosen target is always among the candidates (``keep_target``), and a
deviation layer's speed cap gives way when every slower target meets someone
(``cap_evasion``).

The **horizon** ``T`` is derived from the profile (:func:`calc_horizon`): the time to brake from
top speed (``max_v / max_accel``) plus a ``reaction_time``, never below ``min_horizon``: what
the robot needs to see to stop or step aside before a person it cannot stop (TurtleBot 2:
2.33 s + 1.5 s, sampled to 4.0 s; TurtleBot 3/4: 2 s). The command sent is the first step of
the chosen rollout, so it lies within one control period's acceleration limits by
construction.

Functions take plain numbers and arrays (PythonRobotics style, units in comments); the robot
is a :class:`~comet_opt.models.profiles.RobotProfile` (``max_v, max_omega, max_accel,
max_alpha, radius, max_reverse``). :func:`ttc_control` chains them,
:func:`ttc_observation_control` reads an :class:`~comet_opt.core.planning.Observation`, and
:class:`TTCPlanner` is the ``ttc`` planner, which the deviation layers steer as they steer DWA
(``ttc-frozone``, ``ttc-comet``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comet_opt.core.errors import ParamsError
from comet_opt.core.planning import Command, Observation, check_observation
from comet_opt.models.profiles import RobotProfile

from .base import BasePlanner, PlannerContext, PlannerOptions
from .kernels import compiled
from .navigation import NavigationCache

__all__ = ["TTCSettings", "TTCPlanner", "PredictedScene", "calc_horizon", "sample_targets",
           "track_targets", "track_targets_numpy", "predict_people_along", "calc_reach",
           "calc_person_gap_minima", "calc_wall_gaps", "calc_wall_gaps_numpy",
           "calc_time_to_collision", "calc_arrival",
           "calc_goal_progress", "calc_costs", "calc_rollout_costs", "ttc_control",
           "ttc_observation_control", "standing_navigation", "person_radii", "group_labels",
           "TTCOptions", "INFEASIBLE_SPEED"]


@dataclass(frozen=True)
class TTCSettings:
    """Settings of the time-to-collision sampler (SI units); the values are the tuned ones
    (``docs/navigation.md``: chosen on corridor seeds 1000-1049, never on the evaluation
    seeds).

    Attributes
    ----------
    n_headings : int
        Target headings evenly round the circle from the goal's (or the steering direction's)
        heading (>= 4); the current heading is always added.
    speed_fractions : tuple of float
        Target cruise speeds as fractions of ``max_v`` (each in [0, 1]); 0 is a stop while
        turning towards the target heading.
    reverse : bool
        Also try backing away straight and at +-30 deg at the profile's ``max_reverse`` (when
        the limits have one > 0).
    reaction_time : float
        Added to the braking time ``max_v / max_accel`` to give the horizon (s, >= 0).
    min_horizon : float
        Shortest horizon (s, > 0).
    horizon : float or None
        A fixed horizon (s, > 0) instead of the derived one (ablations); None: derived.
    sim_dt : float
        Rollout step after the first one (s, > 0); the first step is the control period.
    turn_time_constant : float
        Heading controller: ``omega = heading error / turn_time_constant`` before the limits
        (s, > 0).
    contact_margin : float
        Gap (m, >= 0) below which a predicted pass counts as a collision for the time to
        collision (sampling and prediction slack).
    social_margin : float
        The same gap (m, >= 0) for people standing still (speed below ``static_speed``),
        except relaxed ones (CoMet's fallback group): the robot does not squeeze between
        standing people. The navigation function's obstacles are grown by it too.
    static_speed : float
        Speed (m/s, > 0) below which a person is standing (SPEC §2's ``static_speed``).
    clearance_margin : float
        Gap (m, > 0) to a person (not relaxed) below which the clearance cost starts.
    wall_margin : float
        Smallest admissible gap to a wall along a rollout (m, >= 0).
    walls_hard : bool
        Rollouts that come closer to a wall are discarded (True), or the walls enter the time
        to collision like people (False: DWA, whose constant arcs over the horizon curl into
        the walls and whose braking test keeps it off them).
    progress_weight, ttc_weight, clearance_weight : float
        Cost weights (>= 0; ``ttc_weight`` in s, the others dimensionless).
    fault_weight : float
        Weight (s, >= 0) of ``1 / t_fault``, ``t_fault`` being the first predicted contact at
        which the robot drives into someone (faster than ``fault_speed`` (m/s, >= 0), with a
        velocity component towards them; SPEC §7's at-fault contact): where every rollout
        meets someone, the one in which the robot is stopped or moving away when it happens
        costs less (0: off, the ablation).
    predict_walls : bool
        People are predicted at constant velocity except that nobody walks through a wall: a
        predicted path that meets one turns off it specularly at the same speed, and the
        members of a known group (``Observation.groups``) turn together, when the first of
        them meets the wall (:func:`predict_people_along`). False: straight through (the
        ablation).
    keep_target : bool
        The previous step's chosen target is tried again (the fan of headings turns with the
        goal's bearing, so without it the plan followed so far may be missing from the next
        fan and a narrow gap it was threading is lost).
    cap_evasion : bool
        Under a deviation layer's ``speed_cap`` (CoMet's ``infeasible`` mode: slow down), faster
        targets are tried too and taken only when every slower one meets someone: slowing
        down never costs the robot its way out of a collision. False: the cap is hard.
    goal_tolerance : float
        A rollout within this distance (m) of the goal has arrived (SPEC §7's success
        distance): it is scored by its arrival time, and what follows is not checked.
    navigation : bool
        :class:`TTCPlanner` measures progress with the navigation function round the people
        standing (True) or with the straight-line distance (False: the ablation).
    stop_times : tuple of float
        The fan's targets are tried again braking to a stop from these times on (s, > 0;
        empty: off, the ablation): where every target driven for the whole horizon meets
        someone, stepping aside and stopping often lets the walkers pass (tuning seeds
        1000-1199 at 50 people: ``ttc`` collisions 0.120 -> 0.070, ``docs/evaluation.md``).
    stop_fractions : tuple of float or None
        Which of ``speed_fractions`` get braking copies (None: every one above 0).
    """

    n_headings: int = 72
    speed_fractions: tuple[float, ...] = (0.0, 1 / 6, 1 / 3, 0.5, 2 / 3, 5 / 6, 1.0)
    reverse: bool = True
    reaction_time: float = 1.5
    min_horizon: float = 2.0
    horizon: float | None = None
    sim_dt: float = 0.2
    turn_time_constant: float = 0.3
    contact_margin: float = 0.05
    social_margin: float = 0.25
    static_speed: float = 0.1
    clearance_margin: float = 0.3
    wall_margin: float = 0.02
    walls_hard: bool = True
    progress_weight: float = 2.0
    ttc_weight: float = 3.0
    clearance_weight: float = 1.0
    fault_weight: float = 3.0
    fault_speed: float = 0.05
    predict_walls: bool = True
    keep_target: bool = True
    cap_evasion: bool = True
    goal_tolerance: float = 0.3
    navigation: bool = True
    stop_times: tuple[float, ...] = (1.0,)
    stop_fractions: tuple[float, ...] | None = (1 / 3, 2 / 3, 1.0)

    def __post_init__(self) -> None:
        if isinstance(self.n_headings, bool) or int(self.n_headings) != self.n_headings \
                or self.n_headings < 4:
            raise ParamsError(f"ttc.n_headings: must be an integer >= 4, got "
                              f"{self.n_headings!r}")
        object.__setattr__(self, "speed_fractions",
                           _numbers("speed_fractions", self.speed_fractions, 0.0, 1.0,
                                    closed=True, nonempty=True))
        object.__setattr__(self, "stop_times", _numbers("stop_times", self.stop_times, 0.0))
        if self.stop_fractions is not None:
            object.__setattr__(self, "stop_fractions",
                               _numbers("stop_fractions", self.stop_fractions, 0.0, 1.0))
        for name in ("min_horizon", "sim_dt", "turn_time_constant", "clearance_margin",
                     "static_speed", "goal_tolerance"):
            val = getattr(self, name)
            if isinstance(val, bool) or not (isinstance(val, (int, float))
                                             and math.isfinite(val) and val > 0):
                raise ParamsError(f"ttc.{name}: must be a finite number > 0, got {val!r}")
        if self.horizon is not None and (isinstance(self.horizon, bool) or not (
                isinstance(self.horizon, (int, float)) and math.isfinite(self.horizon)
                and self.horizon > 0)):
            raise ParamsError(f"ttc.horizon: must be a finite number > 0 or None, got "
                              f"{self.horizon!r}")
        for name in ("reaction_time", "contact_margin", "social_margin", "wall_margin",
                     "progress_weight", "ttc_weight", "clearance_weight", "fault_weight",
                     "fault_speed"):
            val = getattr(self, name)
            if isinstance(val, bool) or not (isinstance(val, (int, float))
                                             and math.isfinite(val) and val >= 0):
                raise ParamsError(f"ttc.{name}: must be a finite number >= 0, got {val!r}")


def _numbers(name: str, value, low: float, high: float = math.inf, closed: bool = False,
             nonempty: bool = False) -> tuple[float, ...]:
    """A tuple of finite numbers in ``(low, high]`` (``[low, high]`` when ``closed``) from a
    sequence or from the command line's ``"a,b"`` (``""`` or ``"()"``: empty)."""
    if isinstance(value, str):
        text = value.replace(" ", "").strip("()[]")
        value = text.split(",") if text else []
    try:
        out = tuple(float(t) for t in value)
    except (TypeError, ValueError):
        out = (math.nan,)
    if (nonempty and not out) or not all(
            math.isfinite(t) and (low <= t if closed else low < t) and t <= high for t in out):
        raise ParamsError(f"ttc.{name}: must be a {'non-empty ' if nonempty else ''}tuple of "
                          f"numbers in {'[' if closed else '('}{low:g}, {high:g}], "
                          f"got {value!r}")
    return out


def calc_horizon(max_v: float, max_accel: float, settings: TTCSettings) -> float:
    """Horizon (s): braking time from top speed plus the reaction time, at least
    ``min_horizon`` (or the fixed ``settings.horizon``).

    >>> round(calc_horizon(0.7, 0.3, TTCSettings()), 3)
    3.833
    """
    if settings.horizon is not None:
        return float(settings.horizon)
    return max(settings.min_horizon, max_v / max_accel + settings.reaction_time)


def sample_targets(heading: float, towards: float, max_v: float, max_reverse: float,
                   settings: TTCSettings, speed_cap: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Targets ``(psi, u)``: world headings (rad) x cruise speeds (m/s), shape ``(S,)`` each.

    The headings are ``towards + 2 pi k / n_headings`` (``towards``: the goal's or the steering
    direction's heading) and the current ``heading``; the speeds ``speed_fractions x max_v``
    capped at ``speed_cap``; with ``reverse`` and ``max_reverse > 0`` three backing targets
    (straight, +-30 deg) at ``-max_reverse`` are added.

    >>> psi, u = sample_targets(0.0, 0.0, 0.7, 0.0, TTCSettings(n_headings=4,
    ...                                                        speed_fractions=(0.0, 1.0)))
    >>> psi.size, float(u.max())
    (10, 0.7)
    """
    n = settings.n_headings
    psi = np.append(towards + 2.0 * math.pi * np.arange(n) / n, heading)
    u = max_v * np.asarray(settings.speed_fractions, float)
    if speed_cap is not None:
        u = np.minimum(u, max(0.0, speed_cap))
    PSI, U = np.meshgrid(psi, np.unique(u), indexing="ij")
    PSI, U = PSI.ravel(), U.ravel()
    if settings.reverse and max_reverse > 0.0:
        PSI = np.append(PSI, heading + np.radians([0.0, 30.0, -30.0]))
        U = np.append(U, np.full(3, -max_reverse))
    return PSI, U


def track_targets(x, y, heading, v, omega, psi: np.ndarray, u: np.ndarray,
                  steps: np.ndarray, max_v: float, max_reverse: float, max_omega: float,
                  max_accel: float, max_alpha: float, turn_time_constant: float,
                  stop_after: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Roll every target out under the robot's limits (:func:`track_targets_numpy`, whose
    docstring says how); from one start state the compiled kernel runs when numba is installed
    (:mod:`comet_opt.planners.kernels`), with the same result bit for bit."""
    kern = compiled()
    if kern is None or not all(np.ndim(a) == 0 for a in (x, y, heading, v, omega)):
        return track_targets_numpy(x, y, heading, v, omega, psi, u, steps, max_v, max_reverse,
                                   max_omega, max_accel, max_alpha, turn_time_constant,
                                   stop_after)
    hp, inv = np.unique(np.asarray(psi, float), return_inverse=True)
    u = np.asarray(u, float).ravel()
    stop = np.full(u.size, steps.size, np.int64) if stop_after is None else \
        np.asarray(stop_after, np.int64).ravel()
    return kern.track(float(x), float(y), float(heading), float(v), float(omega), hp,
                      inv.astype(np.int64).ravel(), u,
                      np.asarray(steps, float).ravel(), float(max_v), float(max_reverse),
                      float(max_omega), float(max_accel), float(max_alpha),
                      1.0 / turn_time_constant, stop)


def track_targets_numpy(x, y, heading, v, omega, psi: np.ndarray, u: np.ndarray,
                        steps: np.ndarray, max_v: float, max_reverse: float, max_omega: float,
                        max_accel: float, max_alpha: float, turn_time_constant: float,
                        stop_after: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Roll every target out under the robot's limits (the numpy reference).

    Per step of length ``h = steps[k]`` (s): the heading error ``e = psi - theta`` asks for
    ``omega = e / turn_time_constant``, at most ``max_omega`` (rad/s) and at most
    ``sqrt(2 max_alpha |e|)`` (so that the turn can stop on ``psi``), reached within
    ``max_alpha h``; the speed asks for ``u max(cos e, 0)`` (m/s), in
    ``[-max_reverse, max_v]``, reached within ``max_accel h``. Accelerations are constant over
    the step (the simulator's model: heading quadratic, speed linear in time); positions by
    Simpson's rule.

    Parameters
    ----------
    x, y, heading, v, omega : float or ndarray, shape (S,)
        Start state of every rollout (m, m, rad, m/s, rad/s).
    psi, u : ndarray, shape (S,)
        Target heading (rad) and cruise speed (m/s) of every rollout.
    steps : ndarray, shape (K,)
        Step lengths (s).
    max_v, max_reverse, max_omega, max_accel, max_alpha : float
        The robot's limits (m/s, m/s, rad/s, m/s^2, rad/s^2).
    turn_time_constant : float
        Heading controller time constant (s).
    stop_after : ndarray of int, shape (S,), optional
        From this step on, a rollout's cruise speed is 0 (it brakes while still turning
        towards ``psi``); None: never.

    Returns
    -------
    X, Y, TH, V, W : ndarray, shape (S, K + 1)
        Positions (m), headings (rad), speeds (m/s, rad/s) at ``t = 0, cumsum(steps)``.
    """
    K = steps.size
    psi = np.asarray(psi, float)
    u = np.asarray(u, float)
    S = psi.shape[0]
    # The heading and the turn rate depend on the target heading only, not on its speed: from
    # one start state they are integrated once per distinct heading (72 + 4 instead of 500)
    if np.ndim(heading) == 0 and np.ndim(omega) == 0:
        hp, inv = np.unique(psi, return_inverse=True)
    else:
        hp, inv = psi, np.arange(S)
    H = hp.shape[0]
    THh, Wh = np.empty((H, K + 1)), np.empty((H, K + 1))
    COS = np.empty((H, K))                     # max(cos(heading error), 0) at each step
    th = np.broadcast_to(np.asarray(heading, float), (H,)).copy()
    ww = np.broadcast_to(np.asarray(omega, float), (H,)).copy()
    THh[:, 0], Wh[:, 0] = th, ww
    inv_tau = 1.0 / turn_time_constant
    for k in range(K):                         # heading, step by step
        h = float(steps[k])
        e = (hp - th + np.pi) % (2.0 * np.pi) - np.pi                   # heading error (rad)
        ae = np.abs(e)
        w_des = np.copysign(np.minimum(np.minimum(ae * inv_tau, max_omega),
                                       np.sqrt((2.0 * max_alpha) * ae)), e)
        ww_new = np.minimum(np.maximum(w_des, ww - max_alpha * h), ww + max_alpha * h)
        COS[:, k] = np.maximum(np.cos(e), 0.0)
        th = th + (0.5 * h) * (ww + ww_new)    # constant angular acceleration: exact
        ww = ww_new
        THh[:, k + 1], Wh[:, k + 1] = th, ww
    V = np.empty((S, K + 1))
    vv = np.broadcast_to(np.asarray(v, float), (S,)).copy()
    V[:, 0] = vv
    for k in range(K):                         # speed, step by step
        h = float(steps[k])
        uk = u if stop_after is None else np.where(k < stop_after, u, 0.0)
        v_des = np.minimum(np.maximum(uk * COS[inv, k], -max_reverse), max_v)
        vv = np.minimum(np.maximum(v_des, vv - max_accel * h), vv + max_accel * h)
        V[:, k + 1] = vv
    # positions, all steps at once: Simpson's rule on the exact heading and speed
    hk = steps[None, :]
    th_mid = THh[:, :-1] + (0.125 * hk) * (3.0 * Wh[:, :-1] + Wh[:, 1:])
    c, sn = np.cos(THh)[inv], np.sin(THh)[inv]
    cm, sm = np.cos(th_mid)[inv], np.sin(th_mid)[inv]
    v_mid = 0.5 * (V[:, :-1] + V[:, 1:])
    dx = (hk / 6.0) * (V[:, :-1] * c[:, :-1] + 4.0 * v_mid * cm + V[:, 1:] * c[:, 1:])
    dy = (hk / 6.0) * (V[:, :-1] * sn[:, :-1] + 4.0 * v_mid * sm + V[:, 1:] * sn[:, 1:])
    X = np.empty((S, K + 1))
    Y = np.empty((S, K + 1))
    X[:, 0] = x
    Y[:, 0] = y
    X[:, 1:] = np.asarray(x, float).reshape(-1, 1) + np.cumsum(dx, axis=1)
    Y[:, 1:] = np.asarray(y, float).reshape(-1, 1) + np.cumsum(dy, axis=1)
    TH, W = THh[inv], Wh[inv]
    return X, Y, TH, V, W


def predict_people_along(positions: np.ndarray, velocities: np.ndarray, times: np.ndarray,
                         walls: np.ndarray | None = None, radii: np.ndarray | float = 0.3,
                         group_of: np.ndarray | None = None, bounces: int = 2) -> np.ndarray:
    """Constant-velocity prediction ``p_i + v_i t_k`` (m), shape ``(K + 1, N, 2)``.

    With ``walls`` (``(M, 2, 2)`` segments): nobody walks through a wall; a person whose
    straight path meets a wall (their disc of ``radii`` touching it) keeps their speed and turns
    off it specularly, at most ``bounces`` times within ``times``; with ``group_of`` (each
    person's group label, -1 alone) the members of a group turn together, when the first of
    them meets a wall (groups keep their formation).
    """
    P = np.asarray(positions, float).reshape(-1, 2)
    Vp = np.asarray(velocities, float).reshape(-1, 2)
    t = np.asarray(times, float)
    out = P[None] + Vp[None] * t[:, None, None]
    if walls is None or P.shape[0] == 0:
        return out
    W = np.asarray(walls, float).reshape(-1, 2, 2)
    if W.shape[0] == 0:
        return out
    r = np.broadcast_to(np.asarray(radii, float), (P.shape[0],))
    a, d = W[:, 0], W[:, 1] - W[:, 0]                            # (M, 2)
    L = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    u = d / L[:, None]                                           # (M, 2) unit directions
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)                    # (M, 2) unit normals
    # only people whose straight path meets a wall's line within the horizon can turn (and,
    # with groups, their group mates): the rest keep the straight prediction
    side0 = ((P[:, :1] - a[None, :, 0]) * n[None, :, 0]
             + (P[:, 1:] - a[None, :, 1]) * n[None, :, 1])                     # (N, M) m
    end = side0 + float(t[-1]) * (Vp[:, :1] * n[None, :, 0] + Vp[:, 1:] * n[None, :, 1])
    near = ((np.abs(end) <= r[:, None]) | (np.sign(end) != np.sign(side0))).any(axis=1)
    if group_of is not None:
        g = np.asarray(group_of)
        near |= (g >= 0) & np.isin(g, g[near & (g >= 0)])
    sub = np.flatnonzero(near)
    if sub.size == 0:
        return out
    out[:, sub] = _bounce(P[sub], Vp[sub], t, (a, u, n, L), r[sub], out[:, sub],
                          None if group_of is None else np.asarray(group_of)[sub], bounces)
    return out


def _bounce(P: np.ndarray, Vp: np.ndarray, t: np.ndarray, walls, r: np.ndarray,
            out: np.ndarray, group_of: np.ndarray | None, bounces: int) -> np.ndarray:
    """:func:`predict_people_along`'s turns off the walls for the people given; ``walls`` is
    ``(start, unit direction, unit normal, length)`` of each segment."""
    N = P.shape[0]
    a, u, n, L = walls
    p0, v0, t0 = P.copy(), Vp.copy(), np.zeros(N)                # each leg's start
    T = float(t[-1])
    for _ in range(bounces):
        rx, ry = p0[:, :1] - a[None, :, 0], p0[:, 1:] - a[None, :, 1]         # (N, M)
        side = rx * n[None, :, 0] + ry * n[None, :, 1]           # signed distance (m)
        vn = (v0[:, :1] * n[None, :, 0] + v0[:, 1:] * n[None, :, 1]) * np.sign(side)
        gap = np.abs(side) - r[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            th = np.where((vn < -1e-9) & (gap >= 0.0), gap / -vn, np.inf)      # (N, M)
        th[th + t0[:, None] >= T] = np.inf                       # beyond the horizon
        th0 = np.where(np.isfinite(th), th, 0.0)
        hx, hy = rx + v0[:, :1] * th0, ry + v0[:, 1:] * th0     # the meeting point, from a
        along = hx * u[None, :, 0] + hy * u[None, :, 1]          # where on the segment
        th = np.where((along >= 0.0) & (along <= L[None]), th, np.inf)
        j = np.argmin(th, axis=1)
        tj = th[np.arange(N), j] + t0                            # absolute time of the bounce
        if group_of is not None:      # a group turns together, when its first member meets a wall
            for g in np.unique(group_of[(group_of >= 0) & np.isfinite(tj)]):
                m = np.flatnonzero(group_of == g)
                first = m[np.argmin(tj[m])]
                tj[m], j[m] = tj[first], j[first]
        idx = np.flatnonzero(tj < T)
        if idx.size == 0:
            break
        nj = n[j[idx]]
        tb = tj[idx]
        ph = p0[idx] + v0[idx] * (tb - t0[idx])[:, None]
        v1 = v0[idx] - 2.0 * np.sum(v0[idx] * nj, axis=1)[:, None] * nj
        late = t[:, None] > tb[None, :]                          # (K+1, n)
        leg = ph[None] + v1[None] * (t[:, None] - tb[None, :])[..., None]
        out[:, idx] = np.where(late[..., None], leg, out[:, idx])
        p0[idx] = ph + 1e-9 * v1                                 # just off the wall
        v0[idx], t0[idx] = v1, tb
    return out


def calc_reach(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Farthest any rollout is from its start at each sample (m), shape ``(K + 1,)``."""
    return np.sqrt(((X - X[:, :1]) ** 2 + (Y - Y[:, :1]) ** 2).max(axis=0))


def calc_person_gap_minima(X: np.ndarray, Y: np.ndarray, predicted: np.ndarray,
                           thr: np.ndarray, contact: np.ndarray, keep: np.ndarray,
                           clearance_margin: float, motion=None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The smallest gaps to the predicted people at every rollout sample, shape ``(S, K+1)``.

    ``G``: ``min_j (d_j^2 - thr_j^2) / (2 thr_j)``, which has the sign of ``d_j - thr_j`` (a
    person within ``thr_j`` (m) of the robot's centre) and equals the smallest such gap to
    first order: what :func:`calc_time_to_collision` needs. ``C``: ``min_j d_j - contact_j``
    over the people in ``keep`` (the clearance), ``inf`` beyond ``clearance_margin``. ``F``
    (None without ``motion``): ``G`` over the samples at which the robot drives into the
    person, ``motion = (vx, vy, moving)`` being the robot's velocity (m/s) and a mask of the
    samples at which it counts as moving, each ``(S, K + 1)``.

    People who cannot come within reach of any rollout at any sample (their distance to the
    start minus :func:`calc_reach` stays beyond both thresholds) change neither and are
    skipped: the result is exact. The rest are accumulated one person at a time on
    ``(S, K + 1)`` arrays (no ``(S, K + 1, N)`` array is formed).
    """
    S, K1 = X.shape
    x0, y0 = X[0, 0], Y[0, 0]
    reach = calc_reach(X, Y)                                             # (K+1,)
    d_start = np.hypot(predicted[:, :, 0] - x0, predicted[:, :, 1] - y0)  # (K+1, N)
    lower = d_start - reach[:, None]                  # no rollout gets closer than this (m)
    need = np.maximum(thr, np.where(keep, contact + clearance_margin, -np.inf))
    relevant = np.flatnonzero((lower < need[None, :]).any(axis=0))
    c_keep = contact[keep]
    same = c_keep.size > 0 and np.ptp(c_keep) <= 1e-12
    kern = compiled()
    if kern is not None:
        z = np.zeros((1, 1))
        VC, VS, moving = motion if motion is not None else (z, z, np.zeros((1, 1), bool))
        G, CC, F = kern.person_gaps(
            np.ascontiguousarray(X, float), np.ascontiguousarray(Y, float),
            np.ascontiguousarray(predicted[:, :, 0]), np.ascontiguousarray(predicted[:, :, 1]),
            np.asarray(thr, float), np.asarray(contact, float), np.asarray(keep, bool),
            relevant.astype(np.int64), bool(same), VC, VS, np.asarray(moving, bool),
            motion is not None)
        if motion is None:
            F = None
    else:
        G = np.full((S, K1), np.inf)
        CC = np.full((S, K1), np.inf)     # squared distances if every contact is equal, else gaps
        F = None
        if motion is not None:
            F = np.full((S, K1), np.inf)
            VC, VS, moving = motion
        for j in relevant:
            dx = X - predicted[None, :, j, 0]
            dy = Y - predicted[None, :, j, 1]
            d2 = dx * dx + dy * dy
            t = float(thr[j])
            g = (d2 - t * t) * (0.5 / t)
            np.minimum(G, g, out=G)
            if F is not None and g.min() < 0.0:     # only people some rollout meets count
                # the robot drives into j: moving, with a velocity component towards j
                towards = moving & ((VC * dx + VS * dy) < 0.0)
                np.minimum(F, np.where(towards, g, np.inf), out=F)
            if keep[j]:
                np.minimum(CC, d2 if same else np.sqrt(d2) - contact[j], out=CC)
    C = np.sqrt(CC) - float(c_keep[0]) if same else CC
    C = np.where(C > clearance_margin, np.inf, C)
    return G, C, F


def calc_wall_gaps(X: np.ndarray, Y: np.ndarray, walls: np.ndarray, radius: float
                   ) -> np.ndarray:
    """Smallest gap (m) between the robot disc (``radius``) at every sample and any wall
    segment ``[[x0, y0], [x1, y1]]`` of ``walls`` (shape ``(M, 2, 2)``); shape of ``X``.
    Compiled when numba is installed (the same bits as :func:`calc_wall_gaps_numpy`)."""
    walls = np.asarray(walls, float).reshape(-1, 2, 2)
    kern = compiled()
    if kern is None or walls.shape[0] == 0 or np.ndim(X) != 2:
        return calc_wall_gaps_numpy(X, Y, walls, radius)
    return kern.wall_gaps(np.ascontiguousarray(X, float), np.ascontiguousarray(Y, float),
                          np.ascontiguousarray(walls), float(radius))


def calc_wall_gaps_numpy(X: np.ndarray, Y: np.ndarray, walls: np.ndarray, radius: float
                         ) -> np.ndarray:
    """:func:`calc_wall_gaps` in numpy (the reference)."""
    walls = np.asarray(walls, float).reshape(-1, 2, 2)
    if walls.shape[0] == 0:
        return np.full(X.shape, np.inf)
    out = np.full(X.shape, np.inf)
    for (ax, ay), (bx, by) in walls:
        ux, uy = bx - ax, by - ay
        L2 = max(ux * ux + uy * uy, 1e-12)
        px, py = X - ax, Y - ay
        t = np.clip((px * ux + py * uy) / L2, 0.0, 1.0)
        dx, dy = px - t * ux, py - t * uy
        np.minimum(out, dx * dx + dy * dy, out=out)
    return np.sqrt(out) - radius


def calc_time_to_collision(gaps: np.ndarray, times: np.ndarray) -> np.ndarray:
    """First time (s) each rollout's gap ``(S, K + 1)`` turns negative, ``inf`` if never.

    Linear interpolation between the last non-negative and the first negative sample (the
    negative sample's time when the one before carries no gap, ``inf``); 0 when the gap is
    already negative at ``t = 0``.
    """
    neg = gaps < 0.0
    anyneg = neg.any(axis=1)
    k = np.argmax(neg, axis=1)
    rows = np.arange(gaps.shape[0])
    kp = np.maximum(k - 1, 0)
    hit = anyneg & (k > 0)
    g0 = np.where(hit, gaps[rows, kp], 0.0)            # >= 0 (inf: no gap measured there)
    g1 = np.where(hit, gaps[rows, k], -1.0)            # < 0
    with np.errstate(invalid="ignore"):
        frac = np.where(np.isfinite(g0), g0 / np.maximum(g0 - g1, 1e-12), 1.0)
    t = times[kp] + frac * (times[k] - times[kp])
    return np.where(anyneg, np.where(k > 0, t, 0.0), np.inf)


def calc_arrival(X: np.ndarray, Y: np.ndarray, goal: np.ndarray, tolerance: float
                 ) -> np.ndarray:
    """Index of the first rollout sample within ``tolerance`` (m) of ``goal``, shape ``(S,)``;
    ``K + 1`` (past the end) for rollouts that do not get there."""
    kern = compiled()
    if kern is not None and X.ndim == 2:
        return kern.arrival(np.ascontiguousarray(X, float), np.ascontiguousarray(Y, float),
                            float(goal[0]), float(goal[1]), float(tolerance))
    near = np.hypot(goal[0] - X, goal[1] - Y) <= tolerance
    return np.where(near.any(axis=1), np.argmax(near, axis=1), X.shape[1])


def calc_goal_progress(X: np.ndarray, Y: np.ndarray, x0: float, y0: float,
                       goal: np.ndarray, direction: float | None = None,
                       arrival: np.ndarray | None = None, times: np.ndarray | None = None,
                       max_v: float = 0.0, navigation=None) -> np.ndarray:
    """Progress (m) of each rollout, shape ``(S,)``.

    Towards ``goal``: the distance to it now minus the distance at the rollout's end, the
    distance being the ``navigation`` function (the path length round standing people and
    walls, :mod:`comet_opt.planners.navigation`; the straight line when None); along a world
    ``direction`` (rad) when given: the advance along it at the rollout's end. A rollout that
    arrives (``arrival``, :func:`calc_arrival`, at ``times[arrival]``) is worth the whole
    distance plus what it could still drive at ``max_v`` in the time left
    (``d0 + max_v (T - t_arrival)``), so that the cost reads as the estimated time to the goal.

    **[choice]** The end, not the closest point along the rollout: with the closest point a
    rollout that backs away scores no progress but no loss either, the same as stopping, and
    gains time to collision; the sampler then fled from head-on walkers out of the corridor's
    start, where the faster walkers caught it (tuning seeds 1000-1099 at 50 people: success
    0.88 -> 0.93, at-fault collisions 0.13 -> 0.11, collisions 0.19 -> 0.23, the last two
    within their intervals; ``docs/evaluation.md``).
    """
    dist = navigation if navigation is not None else (
        lambda A, B: np.hypot(goal[0] - A, goal[1] - B))
    d0 = float(dist(np.array([x0]), np.array([y0]))[0])
    if direction is not None:
        p = (X[:, -1] - x0) * math.cos(direction) + (Y[:, -1] - y0) * math.sin(direction)
    else:
        p = d0 - dist(X[:, -1], Y[:, -1])
    if arrival is not None and times is not None:
        got = arrival < X.shape[1]
        if got.any():
            t_a = times[np.minimum(arrival, times.size - 1)]
            p = np.where(got, d0 + max_v * (times[-1] - t_a), p)
    return p


def calc_costs(progress: np.ndarray, ttc: np.ndarray, clearance: np.ndarray, max_v: float,
               horizon: float, settings: TTCSettings) -> np.ndarray:
    """The cost of every rollout (module docstring), shape ``(S,)``.

    ``progress`` (m), ``ttc`` (s, ``inf`` = none within the horizon), ``clearance`` (m,
    ``inf`` = nobody), ``horizon`` (s).

    >>> calc_costs(np.array([2.8, 0.0]), np.array([np.inf, 1.0]), np.array([1.0, 0.0]),
    ...            0.7, 4.0, TTCSettings()).round(3).tolist()
    [0.0, 6.0]
    """
    s = settings
    progress_cost = 1.0 - progress / (max_v * horizon)
    ttc_cost = np.where(np.isfinite(ttc), s.ttc_weight / np.maximum(ttc, 1e-3), 0.0)
    short = np.maximum(s.clearance_margin - clearance, 0.0) / s.clearance_margin
    return s.progress_weight * progress_cost + ttc_cost + s.clearance_weight * short * short


@dataclass(frozen=True)
class PredictedScene:
    """What rollouts are checked against: people now, predicted along the rollout times, their
    contact distances (robot + body radius, m) and relaxed mask; walls and the robot radius.

    Built with :meth:`build`."""

    positions: np.ndarray        # (N, 2)
    speed: np.ndarray            # (N,) m/s
    predicted: np.ndarray        # (K + 1, N, 2)
    contact: np.ndarray          # (N,)
    relaxed: np.ndarray | None   # (N,) bool
    walls: np.ndarray            # (M, 2, 2)
    radius: float

    @classmethod
    def build(cls, people_p: np.ndarray, people_v: np.ndarray, people_r: np.ndarray,
              robot_radius: float, walls: np.ndarray, times: np.ndarray,
              relaxed: np.ndarray | None = None, predict_walls: bool = False,
              group_of: np.ndarray | None = None) -> PredictedScene:
        """People at constant velocity over ``times`` (s), walls ``(M, 2, 2)`` (m)."""
        P = np.asarray(people_p, float).reshape(-1, 2)
        Vp = np.asarray(people_v, float).reshape(-1, 2)
        pred = predict_people_along(P, Vp, times, walls if predict_walls else None,
                                    np.asarray(people_r, float).reshape(-1), group_of)
        return cls(P, np.hypot(Vp[:, 0], Vp[:, 1]), pred,
                   float(robot_radius) + np.asarray(people_r, float).reshape(-1),
                   None if relaxed is None else np.asarray(relaxed, bool).reshape(-1),
                   np.asarray(walls, float).reshape(-1, 2, 2), float(robot_radius))


def calc_rollout_costs(X: np.ndarray, Y: np.ndarray, x: float, y: float,
                       goal: np.ndarray, direction: float | None, times: np.ndarray,
                       scene: PredictedScene, max_v: float, horizon: float, settings: TTCSettings,
                       navigation=None, TH: np.ndarray | None = None, V: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cost, time to collision (s), clearance (m) and wall feasibility of rollouts ``(S, K+1)``.

    Rollout samples ``X, Y`` (m) at ``times`` (s, from 0) start at the robot's ``(x, y)``.
    The time to collision is the first time a rollout comes within the margin of a predicted
    person (``social_margin`` from people standing still who are not relaxed,
    ``contact_margin`` from everyone else; someone already closer counts from the current gap),
    the clearance its smallest gap to a person who is not relaxed; what follows an arrival at
    the goal does not count (the trial is over). The cost is :func:`calc_costs`, plus
    ``fault_weight / t_fault`` when the rollouts' headings ``TH`` and speeds ``V`` are given:
    ``t_fault`` is the first time the rollout comes within the margin of someone while driving
    into them (faster than ``fault_speed``, with a velocity component towards them: SPEC §7's
    at-fault contact), so that where every rollout meets someone the robot is stopped or moving
    away when it does. With ``walls_hard``, rollouts that come within ``wall_margin`` of a wall
    cost ``inf``, unless every rollout does, in which case the cost is minus the smallest wall
    gap (the rollout that keeps farthest from the walls wins); otherwise walls enter the time
    to collision. ``navigation`` is the distance to the goal of :func:`calc_goal_progress`.
    """
    s = settings
    S = X.shape[0]
    ttc = np.full(S, np.inf)
    t_fault = np.full(S, np.inf)
    clearance = np.full(S, np.inf)
    arrival = calc_arrival(X, Y, goal, s.goal_tolerance)
    # what follows an arrival does not count: the time to collision of ``A - offset`` and the
    # row minima of ``A`` up to each rollout's arrival (compiled, or numpy on a mask)
    kern = compiled()
    if kern is not None:
        def crossing(A, offset=0.0):
            return kern.first_crossing(A, arrival, times, offset)

        def row_min(A):
            return kern.min_until(A, arrival)
    else:
        after = np.arange(X.shape[1])[None, :] > arrival[:, None]         # (S, K+1)

        def crossing(A, offset=0.0):
            A = np.where(after, np.inf, A)
            return calc_time_to_collision(A - offset if offset else A, times)

        def row_min(A):
            return np.where(after, np.inf, A).min(axis=1)
    P = scene.positions
    if P.shape[0]:
        now = np.hypot(P[:, 0] - x, P[:, 1] - y) - scene.contact                # (N,)
        # the social margin from people standing still (not relaxed), contact otherwise;
        # someone already inside the margin counts from the current gap (moving away pays)
        social = scene.speed < s.static_speed
        if scene.relaxed is not None:
            social &= ~scene.relaxed
        margin = np.where(social, s.social_margin, s.contact_margin)
        thr = scene.contact + np.minimum(margin, now - 1e-3)                     # (N,) m
        keep = np.ones(P.shape[0], bool) if scene.relaxed is None else ~scene.relaxed
        motion = None
        if s.fault_weight > 0 and TH is not None and V is not None:
            motion = (V * np.cos(TH), V * np.sin(TH), np.abs(V) > s.fault_speed)
        G, C, F = calc_person_gap_minima(X, Y, scene.predicted, thr, scene.contact, keep,
                                         s.clearance_margin, motion)
        ttc = crossing(G)
        clearance = row_min(C)
        if F is not None:
            t_fault = crossing(F)
    progress = calc_goal_progress(X, Y, x, y, goal, direction, arrival, times, max_v,
                                  navigation)
    ok = np.ones(S, bool)
    wall_gap = None                     # (S,): each rollout's smallest gap to a wall
    if scene.walls.shape[0]:
        W = calc_wall_gaps(X, Y, scene.walls, scene.radius)
        wall_gap = row_min(W)
        if not s.walls_hard:            # walls count like people, in the time to collision
            ttc = np.minimum(ttc, crossing(W, s.wall_margin))
    cost = calc_costs(progress, ttc, clearance, max_v, horizon, s)
    if s.fault_weight > 0:
        cost = cost + np.where(np.isfinite(t_fault),
                               s.fault_weight / np.maximum(t_fault, 1e-3), 0.0)
    if wall_gap is not None and s.walls_hard:
        ok = wall_gap >= s.wall_margin
        cost = np.where(ok, cost, np.inf) if ok.any() else -wall_gap
    return cost, ttc, clearance, ok


def ttc_control(x: float, y: float, heading: float, v: float, omega: float, limits,
                people_p: np.ndarray, people_v: np.ndarray, people_r: np.ndarray,
                walls: np.ndarray, goal: np.ndarray, dt: float, settings: TTCSettings,
                direction: float | None = None, relaxed: np.ndarray | None = None,
                speed_cap: float | None = None, navigation=None, previous=None,
                group_of: np.ndarray | None = None) -> tuple[float, float, dict]:
    """One step of the sampler: the command ``(v, omega)`` (m/s, rad/s) and diagnostics.

    Parameters
    ----------
    x, y, heading, v, omega : float
        Robot pose (m, m, rad) and speeds (m/s, rad/s), world frame.
    limits : RobotProfile
        ``max_v, max_omega, max_accel, max_alpha, radius`` and ``max_reverse``.
    people_p, people_v : ndarray, shape (N, 2)
        People's positions (m) and velocities (m/s) (those the sensor sees).
    people_r : ndarray, shape (N,)
        People's body radii (m).
    walls : ndarray, shape (M, 2, 2)
        Wall segments (m).
    goal : ndarray, shape (2,)
        Goal position (m).
    dt : float
        Control period (s): the first rollout step, so the command is reachable in one period.
    settings : TTCSettings
        Sampling, horizon, margins and weights.
    direction : float, optional
        World direction (rad) to make progress along instead of the goal (a deviation layer).
    relaxed : ndarray of bool, shape (N,), optional
        People whose social margin is dropped (contact margin, no clearance cost): CoMet's
        fallback group.
    speed_cap : float, optional
        Largest cruise speed this step (m/s); with ``cap_evasion`` faster targets are taken
        when every slower one meets someone.
    navigation : callable, optional
        ``navigation(X, Y)``: path length to the goal (m) round static obstacles
        (:class:`~comet_opt.planners.navigation.NavigationFunction`); the straight line when
        None.
    previous : (float, float) or (float, float, float or None), optional
        The previous step's chosen target ``(psi, u)``, tried again (``keep_target``), with
        the time (s, from the previous step) at which it brakes (``info["brake"]``).
    group_of : ndarray of int, shape (N,), optional
        Each person's known group (-1: alone), for the wall-aware prediction
        (:func:`group_labels`).

    Returns
    -------
    v, omega : float
        The command: the speeds at the end of the first step of the chosen rollout.
    info : dict
        ``mode`` (``free``: no predicted collision within the horizon; ``evade``: every
        rollout meets someone, the latest meeting is weighed against progress; ``wall``: every
        rollout touches a wall), ``ttc`` (s) and ``clearance`` (m) of the chosen rollout,
        ``target`` ``(psi, u)``, ``brake`` (s from now: when the chosen rollout brakes, None
        if it does not), ``candidates`` and ``horizon`` (s).
    """
    s = settings
    max_v, max_a = float(limits.max_v), float(limits.max_accel)
    max_rev = float(getattr(limits, "max_reverse", 0.0))
    T = calc_horizon(max_v, max_a, s)
    K = max(1, int(math.ceil((T - dt) / s.sim_dt - 1e-9)) + 1)
    steps = np.full(K, s.sim_dt)
    steps[0] = dt
    times = np.concatenate([[0.0], np.cumsum(steps)])
    goal = np.asarray(goal, float)
    towards = direction if direction is not None else math.atan2(goal[1] - y, goal[0] - x)
    soft = s.cap_evasion and speed_cap is not None
    psi, u = sample_targets(heading, towards, max_v, max_rev, s, None if soft else speed_cap)
    stop = np.full(psi.size, K, np.int64)      # the step from which each rollout brakes
    if s.stop_times:                           # the fan again, braking after stop_times
        go = u > 0.0
        if s.stop_fractions is not None:
            go &= np.isin(u, max_v * np.asarray(s.stop_fractions, float))
        go = np.flatnonzero(go)
        for ts in s.stop_times:
            k = int(np.searchsorted(times, ts - 1e-9))
            if 0 < k < K:
                psi, u = np.append(psi, psi[go]), np.append(u, u[go])
                stop = np.append(stop, np.full(go.size, k, np.int64))
    if previous is not None:
        pu = previous[1] if speed_cap is None or soft else min(previous[1], speed_cap)
        psi, u = np.append(psi, previous[0]), np.append(u, pu)
        brake = previous[2] if len(previous) > 2 else None     # still braking at the same time
        stop = np.append(stop, K if brake is None else
                         int(np.searchsorted(times, brake - dt - 1e-9)))
    X, Y, TH, V, W = track_targets(x, y, heading, v, omega, psi, u, steps, max_v, max_rev,
                                  float(limits.max_omega), max_a, float(limits.max_alpha),
                                  s.turn_time_constant, stop)
    scene = PredictedScene.build(people_p, people_v, people_r, float(limits.radius), walls,
                                 times, relaxed, s.predict_walls, group_of)
    cost, ttc, clearance, wall_ok = calc_rollout_costs(X, Y, x, y, goal, direction, times,
                                                       scene, max_v, float(times[-1]), s,
                                                       navigation, TH, V)
    if soft:
        # slow down (speed_cap) unless every slow rollout collides: then evade at any speed
        over = u > speed_cap + 1e-9
        safe_slow = ~over & wall_ok & ~np.isfinite(ttc)
        if safe_slow.any():
            cost = np.where(over, np.inf, cost)
    best = int(np.argmin(cost))
    mode = "wall" if not wall_ok.any() else (
        "evade" if np.isfinite(ttc[wall_ok]).all() else "free")
    info = {"mode": mode, "ttc": float(ttc[best]), "clearance": float(clearance[best]),
            "target": (float(psi[best]), float(u[best])), "candidates": int(psi.size),
            "horizon": float(times[-1]),
            "brake": float(times[stop[best]]) if stop[best] < K else None}
    return float(V[best, 1]), float(W[best, 1]), info


def ttc_observation_control(obs: Observation, robot: RobotProfile, settings: TTCSettings,
                            person_radius: float = 0.3, direction: float | None = None,
                            relaxed_ids: frozenset[int] = frozenset(),
                            speed_cap: float | None = None, navigation=None, previous=None
                            ) -> tuple[Command, dict]:
    """:func:`ttc_control` on an :class:`Observation` (the signature of ``dwa_control``);
    ``person_radius`` (m) for people whose body radius is unknown."""
    r = obs.robot
    n = len(obs.people)
    P = np.array([p.position for p in obs.people]).reshape(n, 2)
    Vp = np.array([p.velocity for p in obs.people]).reshape(n, 2)
    radii = person_radii(obs.people, person_radius)
    relaxed = np.array([p.id in relaxed_ids for p in obs.people], bool)
    v, w, info = ttc_control(r.position[0], r.position[1], r.heading, obs.v, obs.omega, robot,
                             P, Vp, radii, obs.walls, r.goal, obs.dt, settings, direction,
                             relaxed, speed_cap, navigation, previous,
                             group_labels(obs) if settings.predict_walls else None)
    return Command(v, w, mode=info["mode"]), info


def group_labels(obs: Observation) -> np.ndarray | None:
    """Index of each observed person's known group (``obs.groups``), -1 for people alone;
    None when the observation carries no groups."""
    if not obs.groups:
        return None
    of = {i: g for g, grp in enumerate(obs.groups) for i in grp.ids}
    return np.array([of.get(p.id, -1) for p in obs.people], int)


def person_radii(people, default: float) -> np.ndarray:
    """Body radius (m) of each person: their own, else ``default``; shape ``(N,)``."""
    return np.array([default if p.radius is None else p.radius for p in people], float)


def standing_navigation(obs: Observation, cache: NavigationCache, robot_radius: float,
                        person_radius: float, social_margin: float, wall_margin: float,
                        static_speed: float, relaxed_ids: frozenset[int] = frozenset()):
    """The navigation function round the people standing in ``obs`` (not relaxed), their
    discs grown by the robot's radius and ``social_margin``, and the walls (``cache`` keeps
    it while they do not change); None when nobody stands (the straight line)."""
    stand = [p for p in obs.people if p.speed < static_speed and p.id not in relaxed_ids]
    if not stand:
        return None
    C = np.array([p.position for p in stand])
    rho = robot_radius + person_radii(stand, person_radius) + social_margin
    return cache.get(obs.robot.goal, obs.robot.position, C, rho, obs.walls,
                     robot_radius + wall_margin)


#: The fraction of the top speed that a deviation layer's ``infeasible`` slow-down keeps on this
#: sampler (``DeviationOptions.infeasible_speed`` of ``ttc-comet`` and ``ttc-frozone``; 0.5
#: under DWA): the sampler takes full responsibility among walkers who do not react, and a
#: robot at half speed is caught by the ones walking its way (``docs/evaluation.md``, tuning
#: seeds).
INFEASIBLE_SPEED = 0.75


@dataclass(frozen=True)
class TTCOptions(PlannerOptions):
    """Options of the ``ttc`` planner: the sampler's settings (:class:`TTCSettings`)."""

    ttc: TTCSettings = TTCSettings()


class TTCPlanner(BasePlanner):
    """The time-to-collision sampler towards the goal (module docstring).

    Keeps the navigation function round the people standing (:func:`standing_navigation`,
    recomputed when they change) and the last step's diagnostics (:attr:`last_info`).
    :meth:`control` is the interface of a base planner under a deviation layer
    (:mod:`comet_opt.planners.steering`: ``ttc-frozone``, ``ttc-comet``).
    """

    Options = TTCOptions
    name = "ttc"

    def __init__(self, context: PlannerContext, options: TTCOptions | None = None) -> None:
        super().__init__(context, options)
        self.settings = self.options.ttc
        self.navigation = NavigationCache()
        self.last_info: dict = {}

    def control(self, observation: Observation, direction: float | None = None,
                relaxed_ids: frozenset[int] = frozenset(), speed_cap: float | None = None
                ) -> Command:
        """One step towards the goal, or along the world ``direction`` (rad), with the social
        margin dropped for ``relaxed_ids`` and the speed at most ``speed_cap`` (m/s)."""
        s = self.settings
        radius = self.context.person_radius
        nf = standing_navigation(observation, self.navigation, self.robot.radius, radius,
                                 s.social_margin, s.wall_margin, s.static_speed,
                                 relaxed_ids) if s.navigation else None
        prev = self.last_info.get("target") if s.keep_target else None
        if prev is not None:
            prev = prev + (self.last_info.get("brake"),)
        cmd, self.last_info = ttc_observation_control(observation, self.robot, s, radius,
                                                      direction, relaxed_ids, speed_cap, nf,
                                                      prev)
        return cmd

    def step(self, observation: Observation) -> Command:
        return self.control(check_observation(observation))
