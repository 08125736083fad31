"""Person positions from a bounding box and the depth image (paper §IV-A, "Estimating Proximity").

The paper takes ``d`` as the mean depth in a small square at the box centre, the bearing as
``psi = (w/2 - x_cen) / w * FOV`` and the position as ``d * [cos psi, sin psi]``. Three
corrections are made here (NOTES, "Depth localisation"):

* **Holes**: zero depth pixels are ignored (the median of the valid pixels is used, which is also
  robust to a patch that straddles the body's edge); with too few valid pixels the person is not
  located.
* **Depth is not range**: a depth camera measures ``Z`` along the optical axis. The surface point
  is ``X = (u - cx) / fx * Z`` to the right, i.e. robot-frame ``x = Z``, ``y = -X``.
* **Body radius**: the depth is the body's front surface, about one radius short of its centre,
  so the point is pushed one ``body_radius`` further along the viewing ray.

The bearing ``atan((cx - u) / fx)`` from the intrinsics is within 0.1 deg; the paper's linear
form ``(w/2 - u) / w * FOV`` (``bearing="linear_fov"``) is exact only at the centre and the edges
and is 1-1.7 deg off in between for a 60-90 deg lens (its error is
``linear_fov_error(intrinsics)``). With ``bearing="linear_fov"`` the paper's formula is used as
written: ``d`` taken as range along the bearing, no body-radius offset unless asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import CameraMount, Intrinsics

__all__ = ["LocalisationSettings", "Localisation", "locate", "linear_fov_error", "box_depth"]


@dataclass(frozen=True)
class LocalisationSettings:
    """Settings of :func:`locate`.

    Attributes
    ----------
    patch : int
        Side of the square at the box centre whose depth is used (pixels, odd >= 1).
    min_valid : float
        Fraction of valid (non-zero) pixels the patch needs, in (0, 1].
    body_radius : float
        Offset from the front surface to the body's centre along the ray (m).
    bearing : str
        ``intrinsics`` (exact) or ``linear_fov`` (the paper's formula).
    max_depth : float
        Depths beyond this are treated as holes (m).
    """

    patch: int = 9
    min_valid: float = 0.25
    body_radius: float = 0.2
    bearing: str = "intrinsics"
    max_depth: float = 10.0

    def __post_init__(self) -> None:
        if int(self.patch) != self.patch or self.patch < 1 or self.patch % 2 == 0:
            raise ValueError(f"localisation.patch: must be an odd integer >= 1, got {self.patch}")
        if not 0 < self.min_valid <= 1:
            raise ValueError("localisation.min_valid: must be in (0, 1]")
        if not (math.isfinite(self.body_radius) and self.body_radius >= 0):
            raise ValueError("localisation.body_radius: must be >= 0")
        if self.bearing not in ("intrinsics", "linear_fov"):
            raise ValueError("localisation.bearing: must be 'intrinsics' or 'linear_fov'")
        if not self.max_depth > 0:
            raise ValueError("localisation.max_depth: must be > 0")


@dataclass(frozen=True)
class Localisation:
    """A located person: robot-frame ground position, depth and bearing used."""

    position: np.ndarray
    depth: float
    bearing: float
    valid_fraction: float


def box_depth(depth: np.ndarray, box: np.ndarray, settings: LocalisationSettings
              ) -> tuple[float, float, float, float]:
    """Median valid depth of the square at the box centre: ``(Z, u, v, valid_fraction)``.

    ``Z`` is NaN when fewer than ``min_valid`` of the patch pixels are valid.
    """
    h, w = depth.shape
    x0, y0, x1, y1 = (float(c) for c in box)
    u, v = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half = settings.patch // 2
    ui, vi = int(round(u)), int(round(v))
    a0, a1 = max(ui - half, 0), min(ui + half + 1, w)
    b0, b1 = max(vi - half, 0), min(vi + half + 1, h)
    if a0 >= a1 or b0 >= b1:
        return math.nan, u, v, 0.0
    patch = depth[b0:b1, a0:a1]
    valid = patch[(patch > 0) & (patch <= settings.max_depth)]
    frac = valid.size / float(settings.patch * settings.patch)
    if frac < settings.min_valid or valid.size == 0:
        return math.nan, u, v, frac
    return float(np.median(valid)), u, v, frac


def locate(box: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
           settings: LocalisationSettings | None = None,
           mount: CameraMount | None = None) -> Localisation | None:
    """Robot-frame ground position of the person in ``box = (x0, y0, x1, y1)`` (pixels).

    Returns ``None`` when the depth patch holds too few valid pixels (holes).
    """
    s = LocalisationSettings() if settings is None else settings
    mount = CameraMount() if mount is None else mount
    Z, u, _, frac = box_depth(depth, box, s)
    if not math.isfinite(Z):
        return None
    if s.bearing == "linear_fov":
        psi = (intrinsics.width / 2.0 - u) / intrinsics.width * intrinsics.hfov   # paper
        d = Z + s.body_radius
        p = d * np.array([math.cos(psi), math.sin(psi)])
    else:
        psi = math.atan2(intrinsics.cx - u, intrinsics.fx)
        surface = np.array([Z, Z * (intrinsics.cx - u) / intrinsics.fx])       # x = Z, y = -X
        r = float(np.hypot(*surface))
        p = surface * (r + s.body_radius) / r
    p = p + [mount.x, mount.y]
    return Localisation(p, Z, psi, frac)


def linear_fov_error(intrinsics: Intrinsics, samples: int = 641) -> float:
    """Largest bearing error (rad) of the paper's linear FOV formula across the image width."""
    u = np.linspace(0.0, intrinsics.width - 1.0, samples)
    exact = np.arctan2(intrinsics.cx - u, intrinsics.fx)
    linear = (intrinsics.width / 2.0 - u) / intrinsics.width * intrinsics.hfov
    return float(np.max(np.abs(exact - linear)))
