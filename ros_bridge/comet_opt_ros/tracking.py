"""Identities and walking vectors for people received as ``geometry_msgs/PoseArray``.

A ``PoseArray`` from an external tracker or detector carries positions only (no ROS 2 people
message exists as a wheel; NOTES.md). The convention of this bridge, documented in
``docs/ros.md``:

- **Positions**: ``pose.position.x, y`` in the ``header.frame_id`` frame, which must be the
  odometry frame (the node checks the frame id); orientations are ignored.
- **Identities**: by nearest-neighbour association between consecutive messages: the globally
  optimal one-to-one assignment (Hungarian algorithm, ``scipy.optimize.linear_sum_assignment``)
  on the distances from each track's predicted position to each detection, rejecting pairs
  farther apart than ``gate``. Unmatched detections start new tracks with fresh ids; tracks
  unseen for ``max_age`` seconds are dropped. The order of the poses carries no meaning.
- **Walking vectors**: an alpha-beta filter per track (the steady-state Kalman filter of the
  constant-velocity model): predict ``x^- = x + v dt``, residual ``r = z - x^-``, then
  ``x = x^- + alpha r`` and ``v = v + (beta / dt) r``. The second sighting of a track
  initialises ``v`` by the finite difference ``(z_2 - z_1) / dt``; a track seen once has
  ``v = 0`` and therefore counts as static (SPEC §2) until its second message. Speeds are
  clipped to ``max_speed``.
- **Bounded work** (:func:`bound_detections`, before the tracker): non-finite poses, people
  beyond ``max_range`` of the robot and all but the ``max_count`` nearest are dropped, and
  detections closer than ``merge_distance`` to a nearer one are merged into it (two detections
  of one body, an ordinary sensor output, are one person), so a message of any size costs the
  tracker and the planner at most ``max_count`` people.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from comet_opt.core.types import Person

__all__ = ["PoseTrackerSettings", "PoseArrayTracker", "BoundedDetections", "bound_detections"]


@dataclass(frozen=True)
class PoseTrackerSettings:
    """Settings of :class:`PoseArrayTracker` (module docstring).

    Attributes
    ----------
    gate : float
        Largest distance (m) between a track's predicted position and a detection for them
        to be associated, > 0.
    alpha, beta : float
        Position and velocity gains of the alpha-beta filter, in (0, 1] and [0, 1].
    max_age : float
        Seconds after which an unseen track is dropped, > 0.
    max_speed : float
        Clip of the estimated walking speed (m/s), > 0.
    merge_distance : float
        Detections closer than this (m, >= 0) are one person (:func:`bound_detections`); two
        bodies' centres are never this close.
    """

    gate: float = 0.8
    alpha: float = 0.6
    beta: float = 0.4
    max_age: float = 1.0
    max_speed: float = 3.0
    merge_distance: float = 0.05

    def __post_init__(self) -> None:
        for name in ("gate", "alpha", "beta", "max_age", "max_speed", "merge_distance"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or \
                    not math.isfinite(val):
                raise ValueError(f"tracker.{name}: expected a finite number, got {val!r}")
        if self.gate <= 0:
            raise ValueError(f"tracker.gate: must be > 0, got {self.gate!r}")
        if not 0 < self.alpha <= 1:
            raise ValueError(f"tracker.alpha: must be in (0, 1], got {self.alpha!r}")
        if not 0 <= self.beta <= 1:
            raise ValueError(f"tracker.beta: must be in [0, 1], got {self.beta!r}")
        if self.max_age <= 0:
            raise ValueError(f"tracker.max_age: must be > 0, got {self.max_age!r}")
        if self.max_speed <= 0:
            raise ValueError(f"tracker.max_speed: must be > 0, got {self.max_speed!r}")
        if self.merge_distance < 0:
            raise ValueError(f"tracker.merge_distance: must be >= 0, got "
                             f"{self.merge_distance!r}")


@dataclass(frozen=True)
class BoundedDetections:
    """What :func:`bound_detections` kept and why the others were dropped (counts)."""

    positions: np.ndarray
    received: int
    non_finite: int = 0
    beyond_range: int = 0
    over_cap: int = 0
    merged: int = 0

    @property
    def dropped(self) -> int:
        return self.received - len(self.positions)

    def summary(self) -> str:
        """One line for the log and the diagnostics ('' when nothing was dropped)."""
        parts = [f"{n} {what}" for n, what in (
            (self.non_finite, "non-finite"), (self.beyond_range, "beyond range"),
            (self.over_cap, "over the cap (farthest)"), (self.merged, "duplicates merged"))
            if n]
        if not parts:
            return ""
        return f"{len(self.positions)} of {self.received} people kept ({', '.join(parts)})"


def bound_detections(positions, center, max_range: float, max_count: int,
                     merge_distance: float = 0.0) -> BoundedDetections:
    """The detections a control step works on: finite, within ``max_range`` (m) of ``center``
    (the robot; None keeps any range), the ``max_count`` nearest, duplicates merged.

    Cost ``O(n)`` in the message size plus ``O(max_count^2)``; the kept positions are in order
    of distance (nearest first), and a merged detection yields to the nearer one.
    """
    Z = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(Z)
    finite = np.all(np.isfinite(Z), axis=1)
    Z = Z[finite]
    non_finite = n - len(Z)
    if center is None:
        d = np.zeros(len(Z))
        beyond = 0
    else:
        d = np.hypot(Z[:, 0] - center[0], Z[:, 1] - center[1])
        near = d <= max_range
        beyond = int(len(Z) - near.sum())
        Z, d = Z[near], d[near]
    over = max(0, len(Z) - max_count)
    if over:
        keep = np.argpartition(d, max_count - 1)[:max_count]
        Z, d = Z[keep], d[keep]
    order = np.argsort(d, kind="stable")
    Z = Z[order]
    merged = 0
    if merge_distance > 0 and len(Z) > 1:
        D = np.hypot(Z[:, None, 0] - Z[None, :, 0], Z[:, None, 1] - Z[None, :, 1])
        close = np.triu(D < merge_distance, k=1)
        drop = np.zeros(len(Z), bool)
        for i in range(len(Z)):             # a kept detection absorbs the later ones near it
            if not drop[i]:
                drop |= close[i] & ~drop
        merged = int(drop.sum())
        Z = Z[~drop]
    Z.setflags(write=False)
    return BoundedDetections(Z, n, non_finite, beyond, over, merged)


@dataclass
class _Track:
    id: int
    x: np.ndarray
    v: np.ndarray
    last_seen: float
    sightings: int = 1


@dataclass
class PoseArrayTracker:
    """People with stable ids and walking vectors from a stream of positions.

    Examples
    --------
    >>> tr = PoseArrayTracker()
    >>> _ = tr.step(0.0, [[1.0, 0.0], [3.0, 0.0]])
    >>> people = tr.step(0.5, [[3.0, 0.25], [1.25, 0.0]])   # order of detections is free
    >>> [(p.id, p.velocity.round(2).tolist()) for p in people]
    [(1, [0.5, 0.0]), (2, [0.0, 0.5])]
    """

    settings: PoseTrackerSettings = field(default_factory=PoseTrackerSettings)
    _tracks: list[_Track] = field(default_factory=list, init=False, repr=False)
    _next_id: int = field(default=1, init=False, repr=False)
    _last_t: float | None = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        """Forget every track (ids start again at 1)."""
        self._tracks.clear()
        self._next_id = 1
        self._last_t = None

    def step(self, t: float, positions) -> list[Person]:
        """Associate the detections at time ``t`` (s) and return the people seen now.

        Raises
        ------
        ValueError
            When ``t`` is earlier than the previous call (call :meth:`reset` after a clock
            reset) or the positions are not ``(n, 2)`` finite numbers.
        """
        Z = np.asarray(positions, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(Z)):
            raise ValueError("people: positions must be finite")
        if self._last_t is not None and t < self._last_t:
            raise ValueError(f"people: stamp {t:.3f} s is earlier than the previous "
                             f"{self._last_t:.3f} s")
        s = self.settings
        self._tracks = [tr for tr in self._tracks if t - tr.last_seen <= s.max_age]
        assigned: dict[int, int] = {}
        if self._tracks and len(Z):
            pred = np.array([tr.x + tr.v * (t - tr.last_seen) for tr in self._tracks])
            cost = np.linalg.norm(pred[:, None, :] - Z[None, :, :], axis=-1)
            rows, cols = linear_sum_assignment(cost)
            assigned = {int(c): int(r) for r, c in zip(rows, cols, strict=True)
                        if cost[r, c] <= s.gate}
        seen: list[_Track] = []
        for j, z in enumerate(Z):
            if j in assigned:
                tr = self._tracks[assigned[j]]
                dt = t - tr.last_seen
                if dt > 0:
                    if tr.sightings == 1:
                        tr.v = (z - tr.x) / dt                     # finite difference
                        tr.x = z.copy()
                    else:
                        x_pred = tr.x + tr.v * dt                  # alpha-beta filter
                        r = z - x_pred
                        tr.x = x_pred + s.alpha * r
                        tr.v = tr.v + (s.beta / dt) * r
                    speed = float(np.hypot(*tr.v))
                    if speed > s.max_speed:
                        tr.v = tr.v * (s.max_speed / speed)
                    tr.sightings += 1
                    tr.last_seen = t
            else:
                tr = _Track(self._next_id, z.copy(), np.zeros(2), t)
                self._next_id += 1
                self._tracks.append(tr)
            seen.append(tr)
        self._last_t = t
        return [Person(tr.id, tr.x.copy(), tr.v.copy()) for tr in sorted(seen, key=lambda r: r.id)]


def __getattr__(name: str):
    if name == "TrackerSettings":
        import warnings

        warnings.warn("TrackerSettings is renamed PoseTrackerSettings (0.2)", DeprecationWarning,
                      stacklevel=2)
        return PoseTrackerSettings
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
