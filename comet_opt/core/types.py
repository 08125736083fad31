"""Typed domain objects: people, faces, groups and the robot (SPEC §1).

All quantities are SI (metres, seconds, radians) in the world (``odom``) frame unless a name
says otherwise. Objects are immutable; arrays are stored as read-only float arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Face", "Person", "RobotState", "Group", "as_vector", "wrap_angle"]


def wrap_angle(a):
    """Wrap angles to (-pi, pi] (SPEC §1). Works on floats and arrays."""
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size``.

    Raises
    ------
    ValueError
        Naming ``name`` when the value has the wrong shape or is not finite.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {arr.tolist()}")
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
        if n == 0.0:
            raise ValueError("face.orientation: must be a non-zero vector")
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
        object.__setattr__(self, "position", as_vector(self.position, 2, "person.position"))
        object.__setattr__(self, "velocity", as_vector(self.velocity, 2, "person.velocity"))
        if self.radius is not None:
            r = self.radius
            if isinstance(r, bool) or not isinstance(r, (int, float, np.floating, np.integer)) \
                    or not (np.isfinite(r) and r > 0):
                raise ValueError(f"person.radius: must be a finite number > 0, got {r!r}")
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
        h = float(self.heading)
        if not np.isfinite(h):
            raise ValueError("robot.heading: must be finite")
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
        members = tuple(sorted(self.members, key=lambda p: p.id))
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
