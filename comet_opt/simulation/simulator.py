"""The simulator loop: observe the crowd, ask the planner, move the robot, move the crowd.

The robot is the unicycle of :mod:`comet_opt.models.unicycle` (speeds in the state, the
commanded speeds reached through accelerations clipped to the profile's limits, integrated
exactly over the control period; it reverses down to the profile's ``max_reverse`` when a
planner asks for a negative speed). One trial ends when the robot is within
``goal_tolerance`` of the goal or at the scenario's time limit; everything needed by the
metrics (SPEC §7) is recorded in a :class:`Trajectory`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from comet_opt.core.params import require_positive
from comet_opt.core.planning import Command, KnownGroup, Observation, Planner
from comet_opt.core.types import Person
from comet_opt.models.profiles import RobotProfile
from comet_opt.models.unicycle import Unicycle

from .crowd import build_crowd
from .scenario import Scenario

__all__ = ["SimConfig", "Trajectory", "run_trial", "scenario_groups"]


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings (SI units).

    Attributes
    ----------
    dt : float
        Control period (s).
    sensor_range : float
        People farther than this from the robot are not observed (m).
    person_radius : float
        Body radius of a person (m).
    goal_tolerance : float
        Success distance to the goal (m), SPEC §7.
    """

    dt: float = 0.2
    sensor_range: float = 7.0
    person_radius: float = 0.3
    goal_tolerance: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, ("dt", "sensor_range", "person_radius", "goal_tolerance"), "sim")


@dataclass
class Trajectory:
    """One recorded trial. ``T`` samples at ``t_k = k dt``; ``T - 1`` commands.

    Attributes
    ----------
    t : (T,)
    position : (T, 2)
    heading, v, w : (T,)
        Robot pose and speeds at each sample.
    command : (T-1, 2)
        Commanded ``(v, w)``.
    admissible : (T-1,) bool
        The planner's own flag per step (informational: the metrics judge admissibility from
        the trajectory, SPEC §7).
    mode : list of str
        The planner's mode per step.
    phi : (T-1,)
        Deviation applied per step (rad).
    people_ids : (N,)
    people_position, people_velocity : (T, N, 2)
        NaN where a person is absent.
    groups : tuple of KnownGroup
        The scenario's groups (size >= 2) with their cohesion level.
    robot : RobotProfile or None
        The robot's limits and radius (the metrics' braking test needs them).
    """

    scenario: Scenario
    planner: str
    dt: float
    robot_radius: float
    person_radius: float
    goal_tolerance: float
    t: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    w: np.ndarray
    command: np.ndarray
    admissible: np.ndarray
    mode: list[str]
    phi: np.ndarray
    people_ids: np.ndarray
    people_position: np.ndarray
    people_velocity: np.ndarray
    groups: tuple[KnownGroup, ...] = ()
    extras: dict = field(default_factory=dict)
    robot: RobotProfile | None = None

    @property
    def reached(self) -> bool:
        return bool(np.hypot(*(self.position[-1] - self.scenario.goal)) <= self.goal_tolerance)


def scenario_groups(scenario: Scenario) -> tuple[KnownGroup, ...]:
    """The scenario's groups of two or more with their pre-assigned cohesion and level (each
    crowd type knows its own: ``crowd.known_groups()``)."""
    return scenario.crowd.known_groups()


def _apply_limits(cmd: Command, v: float, w: float, limits: RobotProfile, dt: float
                  ) -> tuple[float, float]:
    """Accelerations ``(a, alpha)`` that move ``(v, w)`` towards the command within limits."""
    vc = float(np.clip(cmd.v, -limits.max_reverse, limits.max_v)) if math.isfinite(cmd.v) \
        else 0.0
    wc = float(np.clip(cmd.omega, -limits.max_omega, limits.max_omega)) \
        if math.isfinite(cmd.omega) else 0.0
    a = float(np.clip((vc - v) / dt, -limits.max_accel, limits.max_accel))
    alpha = float(np.clip((wc - w) / dt, -limits.max_alpha, limits.max_alpha))
    return a, alpha


def run_trial(scenario: Scenario, planner: Planner, limits: RobotProfile,
              config: SimConfig | None = None, planner_name: str = "",
              record: Callable[[int, Observation, Command, Planner], None] | None = None
              ) -> Trajectory:
    """Run ``planner`` on ``scenario`` until the goal or the time limit.

    Observations carry the people within ``sensor_range`` (present ones only), the scenario's
    groups and walls. The returned trajectory has one more sample than commands. ``record``,
    when given, is called after each planner step as ``record(step, observation, command,
    planner)`` (a recording keeps what it needs, e.g. ``planner.scene``; the trajectory itself
    carries nothing extra).
    """
    cfg = SimConfig() if config is None else config
    dt = cfg.dt
    model = Unicycle(dt, "exact")
    crowd = build_crowd(scenario, dt, cfg.person_radius, robot_radius=limits.radius)
    groups = scenario_groups(scenario)
    ids = np.asarray(crowd.ids, int)
    steps = int(math.ceil(scenario.time_limit / dt))
    x = np.array([scenario.start[0], scenario.start[1], scenario.heading, 0.0, 0.0])
    goal = scenario.goal
    T_state, cmds, adm, modes, phis = [], [], [], [], []
    PP, PV = [], []
    for k in range(steps + 1):
        P, V = crowd.observe()
        PP.append(P)
        PV.append(V)
        T_state.append(x.copy())
        if np.hypot(*(x[:2] - goal)) <= cfg.goal_tolerance or k == steps:
            break
        d = np.hypot(P[:, 0] - x[0], P[:, 1] - x[1]) if P.size else np.zeros(0)
        seen = np.flatnonzero(np.isfinite(d) & (d <= cfg.sensor_range))
        people = tuple(Person(int(ids[i]), P[i], V[i]) for i in seen)
        obs = Observation(k * dt, x[:2], float(x[2]), float(x[3]), float(x[4]), goal, people,
                          groups, scenario.walls, dt)
        cmd = planner.step(obs)
        if record is not None:
            record(k, obs, cmd, planner)
        a, alpha = _apply_limits(cmd, float(x[3]), float(x[4]), limits, dt)
        x = np.asarray(model.step(x, [a, alpha]), float)
        x[3] = float(np.clip(x[3], -limits.max_reverse, limits.max_v))
        x[4] = float(np.clip(x[4], -limits.max_omega, limits.max_omega))
        cmds.append((cmd.v, cmd.omega))
        adm.append(bool(cmd.admissible))
        modes.append(cmd.mode)
        phis.append(float(cmd.phi))
        crowd.advance(dt, x[:2].copy(), np.array([x[3] * math.cos(x[2]),
                                                  x[3] * math.sin(x[2])]))
    S = np.asarray(T_state)
    T = S.shape[0]
    N = ids.size
    return Trajectory(
        scenario=scenario, planner=planner_name, dt=dt, robot_radius=limits.radius,
        person_radius=cfg.person_radius, goal_tolerance=cfg.goal_tolerance,
        t=dt * np.arange(T), position=S[:, :2].copy(), heading=S[:, 2].copy(),
        v=S[:, 3].copy(), w=S[:, 4].copy(),
        command=np.asarray(cmds, float).reshape(-1, 2), admissible=np.asarray(adm, bool),
        mode=modes, phi=np.asarray(phis, float),
        people_ids=ids, people_position=np.asarray(PP, float).reshape(T, N, 2),
        people_velocity=np.asarray(PV, float).reshape(T, N, 2), groups=groups, robot=limits)
