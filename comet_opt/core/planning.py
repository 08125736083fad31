"""The planner interface's data: what a planner sees (:class:`Observation`) and returns
(:class:`Command`), and the :class:`Planner` protocol (one verb for the loop, as do-mpc).

These types sit at the bottom of the layering so that the simulator, the ROS node and every
planner share them without importing each other.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import InputError
from .types import Person, RobotState, as_vector, check_people

__all__ = ["Command", "KnownGroup", "Observation", "Planner", "check_observation"]


@dataclass(frozen=True)
class Command:
    """A unicycle velocity command: the **target** speeds for the next control period.

    The robot reaches them through accelerations within its profile's limits (the simulator's
    unicycle and a real base both do), so a command outside the dynamic window is not an
    error, only not reached within one period. Planners that must know where the robot will
    be (DWA, the MPC) return commands that are reachable within one period.

    Attributes
    ----------
    v : float
        Forward speed (m/s); negative drives backwards (down to the profile's
        ``max_reverse``).
    omega : float
        Angular speed (rad/s), counter-clockwise positive.
    admissible : bool
        The planner's own view of whether it found an admissible command (informational:
        outcomes are judged by the environment from the trajectory, SPEC §7).
    mode : str
        What the planner did (``free``, ``avoid``, ``fallback``, ``phi_1``, ``phi_2``,
        ``infeasible``, ``frozen`` ...), recorded per step.
    phi : float
        The deviation applied to the goal direction this step (rad), 0 when none.
    """

    v: float
    omega: float
    admissible: bool = True
    mode: str = ""
    phi: float = 0.0

    @property
    def w(self) -> float:
        """Deprecated alias of :attr:`omega` (0.1.x); removed in the next release."""
        warnings.warn("Command.w is deprecated; use Command.omega", DeprecationWarning,
                      stacklevel=2)
        return self.omega


@dataclass(frozen=True)
class KnownGroup:
    """A group the scenario knows: member ids and its pre-assigned cohesion (``C_tot``).

    ``cohesion`` is None when the scenario knows membership only (the replayed data), in which
    case planners compute it with :func:`comet_opt.method.cohesion.group_cohesion` (SPEC §3).
    """

    ids: tuple[int, ...]
    cohesion: float | None = None
    level: str | None = None


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one control step (world frame, SI units).

    The robot's state is carried once, as the unicycle's: pose, forward and angular speed
    (:attr:`robot` gives it as a :class:`RobotState` with the ground velocity
    ``v (cos, sin)(heading)``).

    Attributes
    ----------
    time : float
        Time (s).
    position : ndarray (2,)
        Robot position (m).
    heading : float
        Robot heading (rad).
    v : float
        Forward speed (m/s), negative when reversing.
    omega : float
        Angular speed (rad/s).
    goal : ndarray (2,)
        Goal position (m).
    people : tuple of Person
        People within the sensor range (with their current velocities).
    groups : tuple of KnownGroup or None
        Groups among ``people`` known to the scenario (ground truth), ``()`` when it knows
        there are none; None when nothing is known about groups (a real robot), in which case
        planners classify them from the people (SPEC §2).
    walls : ndarray, shape (K, 2, 2)
        Static wall segments ``[[x0, y0], [x1, y1]]``.
    dt : float
        Control period (s).
    """

    time: float
    position: np.ndarray
    heading: float
    v: float
    omega: float
    goal: np.ndarray
    people: tuple[Person, ...] = ()
    groups: tuple[KnownGroup, ...] | None = None
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    dt: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_vector(self.position, 2, "observation.position"))
        object.__setattr__(self, "goal", as_vector(self.goal, 2, "observation.goal"))
        people = tuple(check_people(self.people, "observation.people"))
        object.__setattr__(self, "people", people)
        if self.groups is not None:
            object.__setattr__(self, "groups", tuple(self.groups))
        walls = np.zeros((0, 2, 2)) if self.walls is None else \
            np.asarray(self.walls, dtype=float).reshape(-1, 2, 2)
        object.__setattr__(self, "walls", walls)
        for name in ("time", "heading", "v", "omega", "dt"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value):
                raise InputError(f"observation.{name}: must be a finite number, got {value!r}")
        if not self.dt > 0:
            raise InputError(f"observation.dt: must be > 0, got {self.dt!r}")
        for name in ("time", "heading", "v", "omega", "dt"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @cached_property
    def robot(self) -> RobotState:
        """Position, heading, ground velocity ``v (cos, sin)(heading)`` and goal."""
        h = self.heading
        return RobotState(self.position, h, [self.v * math.cos(h), self.v * math.sin(h)],
                          self.goal)

    @classmethod
    def of(cls, time: float, robot: RobotState, omega: float, people=(), groups=None,
           walls=None, dt: float = 0.2) -> Observation:
        """From a :class:`RobotState` (its speed is the velocity along the heading)."""
        h = robot.heading
        v = float(robot.velocity[0] * math.cos(h) + robot.velocity[1] * math.sin(h))
        return cls(time, robot.position, h, v, omega, robot.goal, people, groups, walls, dt)

    @property
    def w(self) -> float:
        """Deprecated alias of :attr:`omega` (0.1.x)."""
        warnings.warn("Observation.w is deprecated; use Observation.omega", DeprecationWarning,
                      stacklevel=2)
        return self.omega


@runtime_checkable
class Planner(Protocol):
    """A local planner: one velocity command per observation.

    Planners built on the scene pipeline (:mod:`comet_opt.method.scene`) also expose the
    scene plan they acted on last as ``scene`` (None before the first step), so that
    visualisation (RViz markers, recordings) shows exactly what drove the command.
    """

    def step(self, observation: Observation) -> Command:  # pragma: no cover - protocol
        ...




def check_observation(observation: Observation) -> Observation:
    """``observation`` itself when it is an :class:`Observation` (else an :class:`InputError`);
    what a planner's ``step`` checks first."""
    if not isinstance(observation, Observation):
        raise InputError(f"observation: expected an Observation, got "
                         f"{type(observation).__name__}")
    return observation
