"""The deviation problem and its result (SPEC §6), shared by every solver.

A :class:`DeviationProblem` holds the robot position ``c``, its velocity ``v_rob``, the goal
``g``, the horizon ``t_h`` and convex :class:`Zone` objects. Reachable targets lie on the circle
``p(phi) = c + R(phi) v_rob t_h`` of radius ``r = |v_rob| t_h``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon

from .errors import CometOptError, ProblemError, SolverError, SolverNotFound
from .types import wrap_angle

__all__ = [
    "CometOptError", "ProblemError", "SolverError", "SolverNotFound",
    "Zone", "DeviationProblem", "DeviationResult", "MODES", "ZONE_KINDS", "wrap_angle",
    "TOL_REL", "TOL_ULP", "local_tolerance", "zone_classes", "inflation_polygon", "inflate",
]

MODES = ("free", "avoid", "fallback", "infeasible")
#: What a zone stands for (named, never positional): a group's PFZ (eq. 14, a fallback
#: candidate), an individual's PFZ, Frozone's PFZ of all potentially freezing people (eq. 1), a
#: static wall, or one of the two half-planes beyond the deviation limit (``cone``). Only
#: ``group`` zones carry a cohesion; solvers read nothing but the geometry and the cohesion.
ZONE_KINDS = ("group", "individual", "frozone", "wall", "cone")


#: Relative part of every geometric tolerance: ``TOL_REL`` times the local scale (the
#: circle's radius ``r``). SPEC §6 decisions (a point in an open zone, a segment meeting one,
#: a point in a closed zone) are made with margin :attr:`DeviationProblem.tolerance`: blocked
#: means deeper than it inside, inside means at most it outside.
TOL_REL = 1e-9
#: Rounding part: ``TOL_ULP`` times the largest absolute coordinate the decision is made
#: from (16 units in the last place), so UTM-scale coordinates keep exact touching exact.
TOL_ULP = 16.0 * float(np.finfo(float).eps)


def local_tolerance(position: np.ndarray, radius: float, zones: Sequence[Zone]) -> float:
    """``TOL_REL * r + TOL_ULP * x`` (:attr:`DeviationProblem.tolerance`)."""
    cx, cy = float(position[0]), float(position[1])
    x = max(abs(cx), abs(cy)) + radius
    for z in zones:
        lo, hi = z.bounds
        if lo[0] <= cx + radius and hi[0] >= cx - radius and \
                lo[1] <= cy + radius and hi[1] >= cy - radius:
            x = max(x, float(np.max(np.abs(z.vertices))))
    return TOL_REL * radius + TOL_ULP * x


def zone_classes(zones: Sequence[Zone], tol: float) -> tuple[int, ...]:
    """Lowest index of a zone with the same hull, per zone (:attr:`DeviationProblem.zone_classes`).

    Zones are swept in order of the mean x of their hull vertices; two zones are the same when
    their hulls have as many vertices and, after aligning the start, every vertex is within
    ``tol`` (max norm) of its counterpart. Zones without interior are their own class.
    """
    n = len(zones)
    rep = list(range(n))
    cand = [k for k in range(n) if zones[k].has_interior]
    if len(cand) < 2:
        return tuple(rep)
    cx = {k: float(zones[k].vertices[:, 0].mean()) for k in cand}
    cand.sort(key=lambda k: (cx[k], k))
    done = [False] * n
    for a, i in enumerate(cand):
        if done[i]:
            continue
        Vi = zones[i].vertices
        members = [i]
        for j in cand[a + 1:]:
            if cx[j] - cx[i] > tol:
                break
            if done[j] or zones[j].vertices.shape != Vi.shape:
                continue
            Vj = zones[j].vertices
            s = int(np.argmin(np.max(np.abs(Vj - Vi[0]), axis=1)))
            if float(np.max(np.abs(np.roll(Vj, -s, axis=0) - Vi))) <= tol:
                members.append(j)
                done[j] = True
        first = min(members)
        for j in members:
            rep[j] = first
    return tuple(rep)


@dataclass(frozen=True)
class Zone:
    """A closed convex freezing zone: the convex hull of ``polygon``'s points.

    Parameters
    ----------
    polygon : array_like, shape (k, 2)
        Points in any order; the convex hull is used (SPEC §6 JSON contract).
    cohesion : float or None
        ``C_tot`` of the zone's group; ``None`` marks an individual's zone, which is never a
        fallback candidate.
    kind : str, optional
        What the zone stands for (:data:`ZONE_KINDS`); default ``group`` when a cohesion is
        given, else ``individual``. Only ``group`` zones carry a cohesion.
    members : tuple of int
        Ids of the people whose zone it is (empty for walls and cone limits).
    velocity : array_like (2,), optional
        How the zone moves (m/s): a group's mean walking vector ``v_avg`` (eq. 13), zero for
        walls and cone limits; None when undefined (Frozone's zone of people walking apart).

    The hull is stored counter-clockwise in ``vertices``; ``A`` (unit outward normals) and ``b``
    describe it as ``{z : A z <= b}``, its interior as ``A z < b``. A hull with no area (a
    point or a segment) has ``has_interior == False`` and blocks nothing (SPEC §6).
    """

    polygon: np.ndarray
    cohesion: float | None = None
    kind: str = ""
    members: tuple[int, ...] = ()
    velocity: np.ndarray | None = field(default=None, repr=False)
    vertices: np.ndarray = field(init=False, repr=False)
    A: np.ndarray = field(init=False, repr=False)
    b: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            pts = np.asarray(self.polygon, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ProblemError("polygon: expected a list of [x, y] points") from exc
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise ProblemError("polygon: expected at least one [x, y] point")
        if not np.all(np.isfinite(pts)):
            raise ProblemError("polygon: coordinates must be finite")
        if self.cohesion is not None:
            c = self.cohesion
            if isinstance(c, bool) or not isinstance(c, (int, float, np.floating)) or \
                    not math.isfinite(c):
                raise ProblemError("cohesion: must be a finite number or null")
            object.__setattr__(self, "cohesion", float(c))
        kind = self.kind or ("group" if self.cohesion is not None else "individual")
        if kind not in ZONE_KINDS:
            raise ProblemError(f"kind: must be one of {ZONE_KINDS}, got {kind!r}")
        if (kind == "group") != (self.cohesion is not None):
            raise ProblemError("cohesion: a group zone has a cohesion, other kinds have none"
                               f" (kind {kind!r}, cohesion {self.cohesion!r})")
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "members", tuple(int(i) for i in self.members))
        if self.velocity is not None:
            vel = _vec2(self.velocity, "velocity")
            object.__setattr__(self, "velocity", vel)
        pts.setflags(write=False)
        object.__setattr__(self, "polygon", pts)
        # shapely's functions rather than its classes' methods (the same GEOS calls, a
        # fraction of the Python overhead: zones are built every control step)
        hull = shapely.convex_hull(shapely.multipoints(pts))
        v = None
        if isinstance(hull, Polygon):
            hull = shapely.orient_polygons(hull)            # exterior counter-clockwise
            v = shapely.get_coordinates(shapely.get_exterior_ring(hull))[:-1]
            v = v[np.any(v != _next(v), axis=1)]                  # no zero-length edges
            if shapely.area(hull) > 0.0 and len(v) >= 3:
                e = _next(v) - v
                n = np.stack([e[:, 1], -e[:, 0]], axis=1)
                n /= np.hypot(n[:, 0], n[:, 1])[:, None]   # hypot: no underflow on tiny edges
                b = np.einsum("ij,ij->i", n, v)
            else:                   # collinear to the last bit: the segment of its extremes
                d = np.linalg.norm(v[:, None] - v[None], axis=-1)
                i, j = np.unravel_index(int(np.argmax(d)), d.shape)
                v = v[[min(i, j), max(i, j)]] if d[i, j] > 0 else v[:1]
                hull = None
        if v is None or hull is None:
            if v is None:
                v = np.asarray(hull.coords if hull.geom_type != "Point" else [hull.coords[0]],
                               dtype=float).reshape(-1, 2)
            n = np.zeros((0, 2))
            b = np.zeros(0)
        for arr in (v, n, b):
            arr.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "A", n)
        object.__setattr__(self, "b", b)

    @property
    def has_interior(self) -> bool:
        return self.A.shape[0] >= 3

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box of the hull: ``(min_xy, max_xy)``."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @cached_property
    def shape(self):
        """The zone as a shapely geometry (Polygon, LineString or Point)."""
        return MultiPoint([tuple(p) for p in self.vertices]).convex_hull

    def to_json(self) -> dict[str, Any]:
        return {"polygon": self.vertices.tolist(), "cohesion": self.cohesion, "kind": self.kind,
                "members": list(self.members)}


def _next(v: np.ndarray) -> np.ndarray:
    """Each vertex's successor round the ring (``np.roll(v, -1, axis=0)``, without its cost)."""
    return np.concatenate((v[1:], v[:1]))


def _vec2(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{name}: expected [x, y]") from exc
    if arr.shape != (2,):
        raise ProblemError(f"{name}: expected [x, y]")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{name}: values must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class DeviationProblem:
    """One deviation problem (SPEC §6, eqs. 15-18).

    Parameters
    ----------
    position : array_like (2,)
        Robot position ``c`` (m).
    velocity : array_like (2,)
        Robot velocity ``v_rob`` (m/s), non-zero.
    goal : array_like (2,)
        Goal ``g`` (m).
    horizon : float
        ``t_h`` (s), > 0.
    zones : sequence of Zone
        Convex freezing zones, closed sets.
    constraint : {"endpoint", "path"}
        What must avoid the zones: the target point (paper) or the whole segment to it.
    fallback_max_cohesion : float
        Cap on the cohesion of fallback candidates (``inf``: no cap).
    """

    position: np.ndarray
    velocity: np.ndarray
    goal: np.ndarray
    horizon: float
    zones: tuple[Zone, ...] = ()
    constraint: str = "endpoint"
    fallback_max_cohesion: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec2(self.position, "robot.position"))
        object.__setattr__(self, "velocity", _vec2(self.velocity, "robot.velocity"))
        object.__setattr__(self, "goal", _vec2(self.goal, "robot.goal"))
        if float(np.hypot(*self.velocity)) <= 0.0:
            raise ProblemError("robot.velocity: must be non-zero")
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, (int, float, np.floating)) or \
                not math.isfinite(h) or h <= 0:
            raise ProblemError("horizon: must be a finite number > 0")
        object.__setattr__(self, "horizon", float(h))
        if isinstance(self.zones, (str, bytes, dict, Zone)) or \
                not isinstance(self.zones, Iterable):
            raise ProblemError(f"zones: expected a sequence of Zone, got "
                               f"{type(self.zones).__name__}")
        zones = tuple(self.zones)
        for k, z in enumerate(zones):
            if not isinstance(z, Zone):
                raise ProblemError(f"zones[{k}]: expected a Zone")
        object.__setattr__(self, "zones", zones)
        if self.constraint not in ("endpoint", "path"):
            raise ProblemError("constraint: must be 'endpoint' or 'path'")
        f = self.fallback_max_cohesion
        if f is None:
            f = math.inf
        if isinstance(f, bool) or not isinstance(f, (int, float, np.floating)) or math.isnan(f):
            raise ProblemError("fallback_max_cohesion: must be a number")
        object.__setattr__(self, "fallback_max_cohesion", float(f))

    @classmethod
    def build(cls, position, velocity, goal, horizon, zones: Sequence = (),
              cohesions: Sequence | None = None, **kwargs) -> DeviationProblem:
        """Build from raw polygons (lists of points) and an optional list of cohesions."""
        cohesions = [None] * len(zones) if cohesions is None else list(cohesions)
        zs = tuple(z if isinstance(z, Zone) else Zone(np.asarray(z, float), c)
                   for z, c in zip(zones, cohesions, strict=True))
        return cls(position, velocity, goal, horizon, zs, **kwargs)

    # -- derived geometry -------------------------------------------------------------------
    @cached_property
    def radius(self) -> float:
        """``r = |v_rob| t_h``."""
        return math.hypot(float(self.velocity[0]), float(self.velocity[1])) * self.horizon

    @cached_property
    def heading(self) -> float:
        """Absolute direction of ``v_rob`` (rad)."""
        return math.atan2(float(self.velocity[1]), float(self.velocity[0]))

    @cached_property
    def goal_phi(self) -> float | None:
        """The deviation that points at the goal, or ``None`` when ``g == c`` (within
        :attr:`tolerance`)."""
        dx = float(self.goal[0] - self.position[0])
        dy = float(self.goal[1] - self.position[1])
        if math.hypot(dx, dy) <= self.tolerance:
            return None
        return wrap_angle(math.atan2(dy, dx) - self.heading)

    def point(self, phi):
        """``p(phi) = c + R(phi) v_rob t_h`` for a float or an array of angles."""
        a = self.heading + np.asarray(phi, dtype=float)
        r = self.radius
        pts = np.stack([self.position[0] + r * np.cos(a), self.position[1] + r * np.sin(a)],
                       axis=-1)
        return pts

    def objective(self, phi):
        """``|p(phi) - g|`` (eqs. 16 and 18)."""
        return np.linalg.norm(self.point(phi) - self.goal, axis=-1)

    def fallback_order(self) -> list[int]:
        """Fallback candidates: group zones (cohesion not null) under the cap, ascending
        cohesion, ties by index (SPEC §6).
        """
        cands = [k for k, z in enumerate(self.zones)
                 if z.cohesion is not None and z.has_interior
                 and z.cohesion <= self.fallback_max_cohesion]
        return sorted(cands, key=lambda k: (self.zones[k].cohesion, k))

    @cached_property
    def scale(self) -> float:
        """The local length scale (m): the circle's radius ``r`` (SPEC §6 decides only
        points of the circle and segments from ``c`` to it). Far goals and far zones do not
        change it."""
        return self.radius

    @cached_property
    def tolerance(self) -> float:
        """Tolerance (m) of every geometric decision of this problem (see :data:`TOL_REL`).

        ``TOL_REL * r + TOL_ULP * x``, where ``x`` is the largest absolute coordinate of the
        robot's disk (``|c|_inf + r``) and of the zones whose bounding box meets it: the
        rounding of the coordinates the decisions are made from. A goal or a zone far from
        the robot changes nothing.
        """
        return local_tolerance(self.position, self.radius, self.zones)

    @cached_property
    def angle_tolerance(self) -> float:
        """The angular tolerance (rad) matching :attr:`tolerance` on the circle:
        ``tolerance / r``. Cuts closer than this are one cut; ties within it are ties."""
        return self.tolerance / self.radius

    @cached_property
    def zone_classes(self) -> tuple[int, ...]:
        """Duplicate zones merged: entry ``k`` is the lowest index of a zone with the same
        hull as zone ``k`` (the same number of vertices, each within :attr:`tolerance`),
        ``k`` itself for the first of its class and for zones without interior.

        Programs build one set of constraints per class
        (:func:`comet_opt.solvers.programs.stages`); the answer is unchanged, since a copy
        blocks exactly what its original blocks.
        """
        return zone_classes(self.zones, self.tolerance)

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": {"position": self.position.tolist(), "velocity": self.velocity.tolist(),
                      "goal": self.goal.tolist()},
            "horizon": self.horizon,
            "zones": [z.to_json() for z in self.zones],
            "constraint": self.constraint,
            "fallback_max_cohesion": (None if math.isinf(self.fallback_max_cohesion)
                                      else self.fallback_max_cohesion),
        }


@dataclass
class DeviationResult:
    """The answer of any deviation solver (SPEC §6).

    Attributes
    ----------
    mode : {"free", "avoid", "fallback", "infeasible"}
    phi : float or None
        Deviation angle (rad, positive = left), ``None`` when infeasible.
    target : ndarray (2,) or None
        ``p(phi)``.
    zone : int or None
        Index of the fallback zone.
    objective : float or None
        ``|target - g|``.
    certificate : object or None
        For the exact solver a :class:`~comet_opt.solvers.exact.Certificate`.
    solver : str
        Registered name of the solver that produced this result.
    status : str
        ``optimal``, ``feasible`` (a local or unproven answer), ``infeasible`` (proven),
        ``local_infeasible`` (a local method found nothing; not a proof), ``time_limit``,
        ``iteration_limit``, ``numerical_error`` or ``error``.
    solve_time : float
        Seconds spent in the solver.
    iterations : int or None
    residual : float or None
        Largest constraint violation of the returned point (m), where the solver reports one.
    extras : dict
        Backend-specific details (optimality gap, selected half-spaces, messages).
    """

    mode: str
    phi: float | None
    target: np.ndarray | None
    zone: int | None
    objective: float | None
    certificate: Any = None
    solver: str = "exact"
    status: str = "optimal"
    solve_time: float = 0.0
    iterations: int | None = None
    residual: float | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """True when the solver returned an answer it claims (free/avoid/fallback)."""
        return self.mode in ("free", "avoid", "fallback") and self.phi is not None

    def to_json(self) -> dict[str, Any]:
        """The command-line output of SPEC §6."""
        return {
            "mode": self.mode,
            "phi": None if self.phi is None else float(self.phi),
            "target": None if self.target is None else [float(x) for x in self.target],
            "zone": None if self.zone is None else int(self.zone),
            "objective": None if self.objective is None else float(self.objective),
        }


# -- inflation (SPEC §5) -----------------------------------------------------------------

def inflation_polygon(params) -> np.ndarray:
    """Regular ``m``-gon circumscribing the circle of radius ``inflation`` (SPEC §5).

    ``params`` is any object with ``inflation`` (m) and ``inflation_sides``
    (:class:`~comet_opt.core.params.CometParams`); the vertices lie at angles
    ``(2k+1) pi / m`` in the world frame.
    """
    m = params.inflation_sides
    R = params.inflation / math.cos(math.pi / m)
    a = (2 * np.arange(m) + 1) * math.pi / m
    return np.stack([R * np.cos(a), R * np.sin(a)], axis=1)


def inflate(points: np.ndarray, params, cohesion: float | None = None,
            kind: str = "", members: Sequence[int] = (),
            velocity: np.ndarray | None = None) -> Zone:
    """Minkowski sum of the convex hull of ``points`` with the inflation polygon, as a Zone
    (``kind``, ``members`` and ``velocity`` as :class:`~comet_opt.core.problem.Zone`)."""
    P = np.asarray(points, float).reshape(-1, 2)
    if params.inflation > 0:
        P = (P[:, None, :] + inflation_polygon(params)[None]).reshape(-1, 2)
    return Zone(P, cohesion, kind, tuple(members), velocity)
