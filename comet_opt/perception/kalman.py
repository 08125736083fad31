"""Walking vectors by a constant-velocity Kalman filter per track (paper §IV-A, "Walking").

State ``x = [x, y, vx, vy]`` in the **world** frame (positions come through odometry first), so
the robot's own motion does not show up as pedestrian motion. ``filterpy``'s ``KalmanFilter``
is used with ``F = [[I, dt I], [0, I]]``, ``H = [I 0]``, white-acceleration process noise with
spectral density ``q`` and measurement noise ``sigma_z`` per axis. New tracks start at the
measured position with zero velocity and a large velocity variance (the paper's "constant
values"). NOTES: filterpy 2.0's ``update`` must get ``z`` as a ``(2, 1)`` column.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from comet_opt.core.params import require_positive

__all__ = ["WalkingFilterSettings", "WalkingVectorFilter", "WalkingVectors"]


@dataclass(frozen=True)
class WalkingFilterSettings:
    """Noise settings: ``q`` (m^2/s^3), ``sigma_z`` (m), initial velocity std (m/s)."""

    q: float = 0.5
    sigma_z: float = 0.1
    sigma_v0: float = 1.0
    max_gap: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, ("q", "sigma_z", "sigma_v0", "max_gap"), "walking_filter")


class WalkingVectorFilter:
    """One track's constant-velocity filter; ``step(t, z) -> (position, velocity)``."""

    def __init__(self, t: float, z: np.ndarray, settings: WalkingFilterSettings) -> None:
        self.settings = settings
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])
        kf.P = np.diag([settings.sigma_z**2] * 2 + [settings.sigma_v0**2] * 2)
        kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        kf.R = np.eye(2) * settings.sigma_z**2
        self.kf = kf
        self.t = float(t)

    def _predict(self, dt: float) -> None:
        q = self.settings.q
        self.kf.F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        a, b, c = dt**3 / 3, dt**2 / 2, dt
        self.kf.Q = q * np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
        self.kf.predict()

    def step(self, t: float, z: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Predict to time ``t`` and, if ``z`` (world position) is given, update."""
        dt = float(t) - self.t
        if dt > 0:
            self._predict(dt)
            self.t = float(t)
        if z is not None:
            self.kf.update(np.asarray(z, float).reshape(2, 1))
        x = self.kf.x.reshape(4)
        return x[:2].copy(), x[2:].copy()


class WalkingVectors:
    """Filters for all tracks: ``step(t, {id: world position}) -> {id: (position, velocity)}``.

    Tracks missing for more than ``max_gap`` seconds are dropped; a track that reappears later
    starts afresh.
    """

    def __init__(self, settings: WalkingFilterSettings | None = None) -> None:
        self.settings = WalkingFilterSettings() if settings is None else settings
        self._filters: dict[int, WalkingVectorFilter] = {}
        self._last: dict[int, float] = {}

    def step(self, t: float, measurements: Mapping[int, np.ndarray]
             ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        out = {}
        for tid, z in measurements.items():
            f = self._filters.get(tid)
            if f is None or t - self._last[tid] > self.settings.max_gap:
                f = self._filters[tid] = WalkingVectorFilter(t, z, self.settings)
                out[tid] = (np.asarray(z, float).copy(), np.zeros(2))
            else:
                out[tid] = f.step(t, z)
            self._last[tid] = float(t)
        for tid in [k for k, last in self._last.items() if t - last > self.settings.max_gap]:
            del self._filters[tid], self._last[tid]
        return out
