"""Typed domain objects: people, faces, groups and the robot (SPEC §1).

All quantities are SI (metres, seconds, radians) in the world (``odom``) frame unless a name
says otherwise. Objects are immutable; arrays are stored as read-only float arrays.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

_F8 = np.dtype(float)

__all__ = ["Face", "Person", "RobotState", "Group", "as_vector", "wrap_angle", "check_people",
           "check_robot"]


def wrap_angle(a):
    """Wrap angles to (-pi, pi] (SPEC §1). Works on floats and arrays."""
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size``.

    Raises
    ------
    InputError
        (a ``ValueError``) naming ``name`` when the value has the wrong shape or is not
        finite.
    """
    if type(value) is np.ndarray and value.dtype == _F8 and value.shape == (size,) \
            and all(map(math.isfinite, value.tolist())):
        arr = value.view()           # the common case, checked without numpy reductions
        arr.setflags(write=False)
        return arr
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise InputError(f"{name}: expected {size} numbers, got {type(value).__name__}")
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name}: expected {size} numbers, got {_short(value)}") from None
    if arr.shape != (size,):
        raise InputError(f"{name}: expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: values must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Face:
    """A detected face: 3-D position ``f_p`` and unit orientation ``f_o`` (z up, SPEC §1)."""

    position: np.ndarray
    orientation: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_vector(self.position, 3, "face.position"))
        o = as_vector(self.orientation, 3, "face.orientation")
        n = float(np.linalg.norm(o))
        if not 0.0 < n < np.inf:
            raise InputError("face.orientation: must be a non-zero vector of finite length")
        o = o / n
        o.setflags(write=False)
        object.__setattr__(self, "orientation", o)


@dataclass(frozen=True)
class Person:
    """A pedestrian: ``id``, ground position ``p`` (m) and velocity ``v`` (m/s), optional face
    and body radius (m; None: the planner's or simulator's default person radius)."""

    id: int
    position: np.ndarray
    velocity: np.ndarray
    face: Face | None = None
    radius: float | None = None

    def __post_init__(self) -> None:
        pid = self.id
        if isinstance(pid, (bool, np.bool_)) or not isinstance(pid, numbers.Integral):
            raise InputError(f"person.id: expected an integer, got {_short(pid)}")
        object.__setattr__(self, "id", int(pid))
        object.__setattr__(self, "position", as_vector(self.position, 2, "person.position"))
        object.__setattr__(self, "velocity", as_vector(self.velocity, 2, "person.velocity"))
        if self.radius is not None:
            r = self.radius
            if isinstance(r, bool) or not isinstance(r, (int, float, np.floating, np.integer)) \
                    or not (np.isfinite(r) and r > 0):
                raise InputError(f"person.radius: must be a finite number > 0, got {r!r}")
            object.__setattr__(self, "radius", float(r))

    @property
    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


@dataclass(frozen=True)
class RobotState:
    """The robot: position, heading (rad), ground velocity ``v_rob`` and goal, world frame."""

    position: np.ndarray
    heading: float
    velocity: np.ndarray
    goal: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_vector(self.position, 2, "robot.position"))
        object.__setattr__(self, "velocity", as_vector(self.velocity, 2, "robot.velocity"))
        object.__setattr__(self, "goal", as_vector(self.goal, 2, "robot.goal"))
        h = self.heading
        if isinstance(h, (bool, np.bool_)) or not isinstance(h, numbers.Real):
            raise InputError(f"robot.heading: expected a number, got {_short(h)}")
        h = float(h)
        if not np.isfinite(h):
            raise InputError("robot.heading: must be finite")
        object.__setattr__(self, "heading", h)

    @property
    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


@dataclass(frozen=True)
class Group:
    """A set of people classified together (SPEC §2). Size 1 is an individual."""

    members: tuple[Person, ...]
    ids: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        members = tuple(sorted(check_people(self.members, "group.members"), key=lambda p: p.id))
        object.__setattr__(self, "members", members)
        object.__setattr__(self, "ids", tuple(p.id for p in members))

    @property
    def size(self) -> int:
        return len(self.members)

    @property
    def positions(self) -> np.ndarray:
        return np.array([p.position for p in self.members], dtype=float).reshape(-1, 2)

    @property
    def velocities(self) -> np.ndarray:
        return np.array([p.velocity for p in self.members], dtype=float).reshape(-1, 2)

    @property
    def centroid(self) -> np.ndarray:
        return self.positions.mean(axis=0)

    @property
    def mean_velocity(self) -> np.ndarray:
        """``v_avg`` of eq. 13: the mean of the members' walking vectors."""
        return self.velocities.mean(axis=0)


def check_people(people: Iterable[Person], name: str = "people") -> list[Person]:
    """``people`` as a list of :class:`Person` (an :class:`InputError` naming ``name`` if not)."""
    if isinstance(people, (str, bytes, dict)) or not isinstance(people, Iterable):
        raise InputError(f"{name}: expected a sequence of Person, got {type(people).__name__}")
    out = list(people)
    for k, p in enumerate(out):
        if not isinstance(p, Person):
            raise InputError(f"{name}[{k}]: expected a Person, got {type(p).__name__}")
    return out


def check_robot(robot: RobotState, name: str = "robot") -> RobotState:
    """``robot`` itself when it is a :class:`RobotState` (else an :class:`InputError`)."""
    if not isinstance(robot, RobotState):
        raise InputError(f"{name}: expected a RobotState, got {type(robot).__name__}")
    return robot
