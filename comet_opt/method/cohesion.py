"""Group cohesion from proximity, walking speed, size and interactions (SPEC §3, eqs. 7-12).

Default constants (``CometParams``): ``K_p = 1``, ``K_w = 1``, ``K_s = 0.5``, ``K_i = 1``,
``eta = 3``, ``tau_low = 3``, ``tau_high = 5``; their reasoning and a sensitivity table are in
``docs/method.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from comet_opt.core.errors import InputError
from comet_opt.core.params import CometParams, check_params
from comet_opt.core.types import Face, Group, Person, check_people

__all__ = ["Cohesion", "MIN_PAIR_DISTANCE", "proximity", "walking", "size", "interaction",
           "interacting", "face_angle", "cohesion_level", "group_cohesion", "mean_speed"]


@dataclass(frozen=True)
class Cohesion:
    """The four components, their sum ``C_tot`` (eq. 12) and the level."""

    C_p: float
    C_w: float
    C_s: float
    C_i: float
    C_tot: float
    level: str

    def to_json(self) -> dict:
        return asdict(self)


#: Floor (m) of each pair distance in eq. 8: people closer than this (two detections at one
#: spot) count as this far apart, so the proximity of coincident members is finite:
#: ``K_p * n / (n (n - 1) * MIN_PAIR_DISTANCE)`` at most (10 for a pair with K_p = 1).
MIN_PAIR_DISTANCE = 0.1


def proximity(positions: np.ndarray, K_p: float,
              floor: float = MIN_PAIR_DISTANCE) -> float:
    """Eq. 8: ``K_p * n / sum_{i != j} max(dist(i, j), floor)`` over ordered pairs."""
    P = np.asarray(positions, float).reshape(-1, 2)
    n = P.shape[0]
    if n < 2:
        raise ValueError("positions: proximity needs at least two members")
    d = P[:, None] - P[None]
    dist = np.maximum(np.hypot(d[..., 0], d[..., 1]), floor)
    np.fill_diagonal(dist, 0.0)
    return K_p * n / float(dist.sum())                                   # ordered pairs


def walking(group_speeds: np.ndarray, all_speeds: np.ndarray, params: CometParams) -> float:
    """Eq. 9: ``K_w * mean(all |v|) / mean(group |v|)``; ``K_w * eta`` for a static group."""
    g = float(np.mean(group_speeds))
    if g < params.static_speed or g <= 0.0:          # a group at rest is static
        return params.K_w * params.eta
    return params.K_w * float(np.mean(all_speeds)) / g


def size(n: int, K_s: float) -> float:
    """Eq. 10: ``K_s * n``."""
    return K_s * n


def face_angle(fi: Face, fj: Face) -> float | None:
    """``theta_ij``: signed ground-plane angle from ``f_o^i`` to ``-f_o^j`` (SPEC §3)."""
    a = fi.orientation[:2]
    b = -fj.orientation[:2]
    if np.hypot(*a) < 1e-12 or np.hypot(*b) < 1e-12:
        return None
    return math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b))


def interacting(fi: Face, fj: Face) -> bool:
    """Eq. 7: ``|f_p^i - f_p^j| > |(f_p^i + f_o^i) - (f_p^j + f_o^j)|`` (faces get closer)."""
    d0 = np.linalg.norm(fi.position - fj.position)
    d1 = np.linalg.norm((fi.position + fi.orientation) - (fj.position + fj.orientation))
    return bool(d0 > d1)


def interaction(faces: Sequence[Face | None], K_i: float) -> float:
    """Eq. 11: ``K_i / n * sum_{i != j} s_ij / cos(theta_ij)`` over ordered pairs with faces.

    ``s_ij = +1`` when the pair interacts (eq. 7), else -1; pairs with ``|theta_ij| > pi/4``
    contribute 0, so each term lies in ``[-sqrt2, -1] U {0} U [1, sqrt2]``.
    """
    n = len(faces)
    total = 0.0
    for i, fi in enumerate(faces):
        for j, fj in enumerate(faces):
            if i == j or fi is None or fj is None:
                continue
            theta = face_angle(fi, fj)
            if theta is None or abs(theta) > math.pi / 4:
                continue
            s = 1.0 if interacting(fi, fj) else -1.0
            total += s / math.cos(theta)
    return K_i * total / n


def cohesion_level(C_tot: float, params: CometParams) -> str:
    """``low`` if ``C_tot < tau_low``, ``high`` if ``C_tot >= tau_high``, else ``medium``."""
    if C_tot < params.tau_low:
        return "low"
    if C_tot >= params.tau_high:
        return "high"
    return "medium"


def mean_speed(people: Sequence[Person]) -> float:
    """``mean_{all N people} |v|``, the numerator of eq. 9 (0 for an empty frame)."""
    if not people:
        return 0.0
    V = np.array([p.velocity for p in people], dtype=float).reshape(-1, 2)
    return float(np.mean(np.hypot(V[:, 0], V[:, 1])))


def group_cohesion(group: Group, people: Sequence[Person], params: CometParams | None = None,
                   velocities_sensed: bool = True, *,
                   frame_mean_speed: float | None = None) -> Cohesion:
    """Cohesion of ``group`` (n >= 2) among the ``people`` detected in the frame (eq. 12).

    A feature that cannot be sensed contributes 0: no faces gives ``C_i = 0``; with
    ``velocities_sensed=False`` ``C_w = 0`` (SPEC §3). ``frame_mean_speed`` is
    :func:`mean_speed` of ``people``, computed once per frame by callers that score many
    groups (the cost is then independent of the number of people); None computes it here.
    """
    params = check_params(params)
    if not isinstance(group, Group):
        raise InputError(f"group: expected a Group, got {type(group).__name__}")
    if frame_mean_speed is None:
        people = check_people(people)       # read only here: O(N) once per frame otherwise
    if group.size < 2:
        raise InputError("group: cohesion needs at least two members (individuals have none)")
    C_p = proximity(group.positions, params.K_p)
    if velocities_sensed:
        group_speeds = np.linalg.norm(group.velocities, axis=1)
        if frame_mean_speed is None:
            frame_mean_speed = mean_speed(people) if people else float(np.mean(group_speeds))
        C_w = walking(group_speeds, np.array([frame_mean_speed]), params)
    else:
        C_w = 0.0
    C_s = size(group.size, params.K_s)
    C_i = interaction([p.face for p in group.members], params.K_i)
    C_tot = C_p + C_w + C_s + C_i
    return Cohesion(C_p, C_w, C_s, C_i, C_tot, cohesion_level(C_tot, params))
