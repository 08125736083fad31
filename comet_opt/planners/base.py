"""What every planner sees and returns: :class:`Observation`, :class:`Command`, :class:`Planner`.

A planner is any object with ``step(observation) -> Command`` (the CrowdNav / do-mpc style: one
verb for the loop). The simulator builds one fresh planner per trial through a factory
``factory(context) -> Planner`` (see :mod:`comet_opt.planners.registry`), so planners may keep
state between steps (warm starts, filters) without a ``reset``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from comet_opt.params import CometParams, require_positive
from comet_opt.types import Person, RobotState

__all__ = ["Command", "KnownGroup", "Observation", "Planner", "PlannerContext", "RobotLimits"]


@dataclass(frozen=True)
class Command:
    """A unicycle velocity command.

    Attributes
    ----------
    v : float
        Forward speed (m/s).
    w : float
        Angular speed (rad/s), counter-clockwise positive.
    admissible : bool
        False when the planner found no admissible command and is braking (a freeze, SPEC §7).
    mode : str
        What the planner did (``free``, ``avoid``, ``fallback``, ``phi_1``, ``phi_2``,
        ``infeasible``, ``frozen`` ...), recorded per step.
    phi : float
        The deviation applied to the goal direction this step (rad), 0 when none.
    """

    v: float
    w: float
    admissible: bool = True
    mode: str = ""
    phi: float = 0.0


@dataclass(frozen=True)
class RobotLimits:
    """Speed and acceleration limits of a unicycle robot (SI units).

    Built from a :class:`comet_opt.models.profiles.RobotProfile` with :meth:`from_profile`.
    """

    max_v: float
    max_omega: float
    max_accel: float
    max_alpha: float
    radius: float
    min_v: float = 0.0

    def __post_init__(self) -> None:
        require_positive(self, ("max_v", "max_omega", "max_accel", "max_alpha", "radius"),
                         "limits")
        if not (np.isfinite(self.min_v) and 0 <= self.min_v < self.max_v):
            raise ValueError("limits.min_v: must be in [0, max_v)")

    @classmethod
    def from_profile(cls, profile) -> RobotLimits:
        """Limits of a ``RobotProfile`` (``comet_opt.models``) or any object with its fields."""
        return cls(float(profile.max_v), float(profile.max_omega), float(profile.max_accel),
                   float(profile.max_alpha), float(profile.radius))


@dataclass(frozen=True)
class KnownGroup:
    """A group the scenario knows: member ids and its pre-assigned cohesion (``C_tot``).

    ``cohesion`` is None when the scenario knows membership only (the replayed data), in which
    case planners compute it with :func:`comet_opt.cohesion.group_cohesion` (SPEC §3).
    """

    ids: tuple[int, ...]
    cohesion: float | None = None
    level: str | None = None


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one control step (world frame, SI units).

    Attributes
    ----------
    time : float
        Simulation time (s).
    robot : RobotState
        Position, heading, ground velocity ``v * (cos, sin)(heading)`` and goal.
    v, w : float
        Current forward and angular speed (m/s, rad/s).
    people : tuple of Person
        People within the sensor range (with their current velocities).
    groups : tuple of KnownGroup
        Groups among ``people`` known to the scenario (ground truth); planners may ignore
        them and classify on their own (SPEC §2).
    walls : ndarray, shape (K, 2, 2)
        Static wall segments ``[[x0, y0], [x1, y1]]``.
    dt : float
        Control period (s).
    """

    time: float
    robot: RobotState
    v: float
    w: float
    people: tuple[Person, ...]
    groups: tuple[KnownGroup, ...] = ()
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    dt: float = 0.2


@dataclass(frozen=True)
class PlannerContext:
    """Everything a planner factory needs to build a planner for one trial."""

    limits: RobotLimits
    dt: float
    params: CometParams = field(default_factory=CometParams)
    person_radius: float = 0.3
    seed: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """A local planner: one velocity command per observation."""

    def step(self, observation: Observation) -> Command:  # pragma: no cover - protocol
        ...
