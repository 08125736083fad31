"""The one frame type of the perception pipeline: colour, depth, intrinsics, time, odometry.

Conventions (SPEC §1): the camera's optical frame has x right, y down, z forward (OpenCV); the
robot frame has x forward, y left, z up, and the camera looks along the robot's x axis from
``CameraMount.height`` above the ground (``CameraMount.x``/``y`` ahead of/left of the robot's
origin). Odometry gives the robot pose in the world (``odom``) frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Intrinsics", "Odometry", "CameraMount", "RGBDFrame"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels): focal lengths ``fx, fy``, principal point ``cx, cy``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"intrinsics.{name}: must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"intrinsics.{name}: must be finite")
            object.__setattr__(self, name, v)
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError("intrinsics.fx: focal lengths must be > 0")

    @classmethod
    def from_fov(cls, width: int, height: int, hfov: float) -> Intrinsics:
        """Square pixels, centred principal point and horizontal field of view ``hfov`` (rad)."""
        f = (width / 2.0) / math.tan(hfov / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def hfov(self) -> float:
        """Horizontal field of view (rad)."""
        return 2.0 * math.atan(self.width / (2.0 * self.fx))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}


@dataclass(frozen=True)
class Odometry:
    """Robot pose in the world frame: position ``(x, y)`` (m) and heading ``yaw`` (rad)."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"odometry.{name}: must be finite")
            object.__setattr__(self, name, v)

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Robot-frame ground points ``(n, 2)`` -> world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        return np.asarray(points, float).reshape(-1, 2) @ R.T + [self.x, self.y]

    def rotate(self, vectors: np.ndarray) -> np.ndarray:
        """Robot-frame 3-D vectors ``(n, 3)`` rotated about z into the world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.asarray(vectors, float).reshape(-1, 3) @ R.T


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the robot: ``x`` ahead, ``y`` left, ``height`` above ground (m).

    The optical axis is horizontal and along the robot's x axis.
    """

    x: float = 0.0
    y: float = 0.0
    height: float = 0.5

    def optical_to_robot(self, points: np.ndarray) -> np.ndarray:
        """Optical-frame points ``(n, 3)`` (x right, y down, z forward) -> robot frame 3-D."""
        P = np.asarray(points, float).reshape(-1, 3)
        return np.stack([P[:, 2] + self.x, -P[:, 0] + self.y, -P[:, 1] + self.height], axis=1)

    def optical_direction_to_robot(self, vectors: np.ndarray) -> np.ndarray:
        V = np.asarray(vectors, float).reshape(-1, 3)
        return np.stack([V[:, 2], -V[:, 0], -V[:, 1]], axis=1)


@dataclass(frozen=True)
class RGBDFrame:
    """One RGB-D frame.

    Attributes
    ----------
    color : ndarray, uint8, shape (H, W, 3)
        BGR image (OpenCV order).
    depth : ndarray, float32, shape (H, W)
        Depth along the optical axis (m); 0 marks a hole (no measurement).
    intrinsics : Intrinsics
        Of the colour image; depth is registered to it.
    timestamp : float
        Seconds.
    odometry : Odometry or None
        Robot pose in the world frame at ``timestamp``; ``None``: the robot frame is the world.
    """

    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    timestamp: float
    odometry: Odometry | None = None

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        color = np.asarray(self.color)
        if color.shape != (h, w, 3) or color.dtype != np.uint8:
            raise ValueError(f"frame.color: expected uint8 ({h}, {w}, 3), got "
                             f"{color.dtype} {color.shape}")
        depth = np.asarray(self.depth, dtype=np.float32)
        if depth.shape != (h, w):
            raise ValueError(f"frame.depth: expected ({h}, {w}), got {depth.shape}")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
        if not math.isfinite(float(self.timestamp)):
            raise ValueError("frame.timestamp: must be finite")
        object.__setattr__(self, "color", color)
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "timestamp", float(self.timestamp))
