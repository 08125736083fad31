"""The exact, closed-form deviation solver (SPEC §6) and its independent verifier.

Each convex zone blocks a union of open arcs of the circle ``p(phi)``. The ends of those arcs
("cuts") are computable in closed form:

* ``endpoint`` mode: the angles where the circle crosses the zone boundary (each edge against
  the circle is a quadratic in the edge parameter);
* ``path`` mode: the blocked set is the angular shadow, seen from ``c``, of the convex set
  ``Z ∩ D(c, r)``, whose extreme directions are those of the zone vertices inside the disk and
  of the boundary-circle crossings.

The objective ``|p(phi) - g|`` grows with the angular distance between ``phi`` and the goal
direction ``phi_g`` (``|p - g|^2 = r^2 + d^2 - 2 r d cos(phi - phi_g)``), so over a closed
admissible set the optimum is ``phi_g`` itself or the admissible cut nearest to it. The solver
evaluates admissibility at ``phi = 0``, at ``phi_g`` and at every cut, and picks the best; no grid,
no sampling. Ties: smaller ``|phi|``, then ``phi > 0`` (SPEC §6).
"""

from __future__ import annotations

import importlib.util
import math
import threading
import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely

from comet_opt.core.params import real_number
from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError, wrap_angle

__all__ = ["solve", "solve_reference", "warm_up", "ExactResult", "Certificate", "Verification",
           "verify", "blocked_mask", "inside_mask", "cut_angles", "merge_cuts", "PackedZones",
           "record", "edge_ends", "RECORD_HEAD", "RECORD_ZONE", "RECORD_EDGE"]

_TWO_PI = 2.0 * math.pi
_PHI0 = np.zeros(1)


#: Layout of a problem's *record*, the one float64 array the compiled kernels read:
#: ``[c_x, c_y, v_x, v_y, g_x, g_y, t_h, fallback cap, path (1.0 / 0.0), K, E]``, then ``K``
#: zone rows ``[first edge, edges, cohesion (nan: none), zone index]``, then ``E`` edge rows
#: ``[n_x, n_y, V_x, V_y, W_x, W_y]`` (unit outward normal, edge start and end). Only zones with
#: interior are listed.
RECORD_HEAD = 11
RECORD_ZONE = 4
RECORD_EDGE = 6


def record(problem: DeviationProblem) -> np.ndarray:
    """The problem as one float64 array (:data:`RECORD_HEAD`; cached on the problem)."""
    rec = problem.__dict__.get("_record")
    if rec is not None:
        return rec
    live = [(k, z) for k, z in enumerate(problem.zones) if z.A.shape[0] >= 3]
    K = len(live)
    rows: list[float] = []
    n = 0
    for k, z in live:
        m = z.A.shape[0]
        rows += (n, m, math.nan if z.cohesion is None else z.cohesion, k)
        n += m
    c, v, g = problem.position, problem.velocity, problem.goal
    head = [*c.tolist(), *v.tolist(), *g.tolist(), problem.horizon,
            problem.fallback_max_cohesion, 1.0 if problem.constraint == "path" else 0.0, K, n,
            *rows]
    rec = np.empty(len(head) + RECORD_EDGE * n)
    rec[:len(head)] = head
    if K:
        edges = rec[len(head):].reshape(n, RECORD_EDGE)
        if K == 1:
            A, V = live[0][1].A, live[0][1].vertices
        else:
            A = np.concatenate([z.A for _, z in live])
            V = np.concatenate([z.vertices for _, z in live])
        edges[:, 0:2] = A
        edges[:, 2:4] = V
        edges[:, 4:6] = edge_ends(V, np.asarray(rows[1::RECORD_ZONE], dtype=np.intp))
    rec.setflags(write=False)
    problem.__dict__["_record"] = rec                       # frozen dataclass: cache by hand
    return rec


def edge_ends(V: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Each edge's end vertex ``W_i = V_{i+1}``, round each zone: ``V`` the start vertices of
    consecutive zones of ``counts`` edges each (the record's edge rows; ``batched.pack_flat``)."""
    nxt = np.arange(1, V.shape[0] + 1)
    last = np.cumsum(counts)
    nxt[last - 1] = last - counts
    return V[nxt]


@dataclass(frozen=True)
class PackedZones:
    """All edges of all zones with interior, stacked for vectorised tests (a view of the
    problem's :func:`record`).

    ``bl`` and ``Vl`` are relative to the robot position ``c``: every decision is made in
    coordinates centred on the robot, so its rounding does not grow with ``|c|`` beyond the
    rounding of the inputs themselves.
    """

    edges: np.ndarray       # (E, 6) [n_x, n_y, V_x, V_y, W_x, W_y]
    table: np.ndarray       # (K, 4) [first edge, edges, cohesion (nan: none), zone index]
    position: np.ndarray    # (2,) the robot position c

    @property
    def A(self) -> np.ndarray:
        """``(E, 2)`` unit outward normals."""
        return self.edges[:, 0:2]

    @property
    def V(self) -> np.ndarray:
        """``(E, 2)`` edge start vertices."""
        return self.edges[:, 2:4]

    @property
    def W(self) -> np.ndarray:
        """``(E, 2)`` edge end vertices."""
        return self.edges[:, 4:6]

    @cached_property
    def b(self) -> np.ndarray:
        """``(E,)`` offsets ``n_i . V_i`` (``{z : A z <= b}``)."""
        return np.einsum("ij,ij->i", self.A, self.V)

    @cached_property
    def starts(self) -> np.ndarray:
        """``(K,)`` first edge of each packed zone."""
        return self.table[:, 0].astype(np.intp)

    @cached_property
    def index(self) -> np.ndarray:
        """``(K,)`` zone index in the problem."""
        return self.table[:, 3].astype(np.intp)

    @cached_property
    def Vl(self) -> np.ndarray:
        """``(E, 2)``: ``V - c``."""
        return self.V - self.position

    @cached_property
    def bl(self) -> np.ndarray:
        """``(E,)`` offsets relative to the robot: ``n_i . (V_i - c)``."""
        return np.einsum("ij,ij->i", self.A, self.Vl)

    @cached_property
    def polar(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per edge: normal angle ``beta``, unit tangent ``T`` (CCW), ``T . (V - c)`` and
        length."""
        beta = np.arctan2(self.A[:, 1], self.A[:, 0])
        T = np.stack([-self.A[:, 1], self.A[:, 0]], axis=1)
        tV = np.einsum("ij,ij->i", T, self.Vl)
        L = np.hypot(self.W[:, 0] - self.V[:, 0], self.W[:, 1] - self.V[:, 1])
        return beta, T, tV, L

    @classmethod
    def of(cls, problem: DeviationProblem) -> PackedZones:
        cached = problem.__dict__.get("_packed")
        if cached is not None:
            return cached
        rec = record(problem)
        K, E = int(rec[9]), int(rec[10])
        t0 = RECORD_HEAD + RECORD_ZONE * K
        packed = cls(rec[t0:t0 + RECORD_EDGE * E].reshape(E, RECORD_EDGE),
                     rec[RECORD_HEAD:t0].reshape(K, RECORD_ZONE), problem.position)
        problem.__dict__["_packed"] = packed
        return packed


def _tol(problem: DeviationProblem) -> float:
    return problem.tolerance


def cut_angles(problem: DeviationProblem, packed: PackedZones | None = None) -> np.ndarray:
    """All cut angles as deviations ``phi`` (unsorted, possibly repeated, in [-pi, pi)).

    Edge ``i`` (unit outward normal ``n_i = (cos beta_i, sin beta_i)``, offset
    ``b'_i = n_i . (V_i - c)`` from the robot) meets the circle where
    ``n_i . r u(psi) = b'_i``, i.e. ``psi = beta_i +- arccos(s_i)`` with ``s_i = b'_i / r``; such
    a point lies on the edge when its coordinate along the edge, ``-T_i . (V_i - c) +- r
    sqrt(1 - s_i^2)``, is in ``[0, L_i]`` (both within the problem's tolerance: an extra
    candidate costs one test, a missing one could cost optimality).
    """
    pz = PackedZones.of(problem) if packed is None else packed
    if pz.A.shape[0] == 0:
        return np.zeros(0)
    beta, _, tV, L = pz.polar
    r = problem.radius
    tol = problem.tolerance
    s = pz.bl / r
    hit = np.abs(s) <= 1.0 + tol / r
    ac = np.arccos(np.clip(s, -1.0, 1.0))
    w = r * np.sqrt(np.maximum(1.0 - s * s, 0.0))
    tc = -tV
    tp = tc + w
    tn = tc - w
    ok = np.concatenate([hit & (tp >= -tol) & (tp <= L + tol),
                         hit & (tn >= -tol) & (tn <= L + tol)])
    parts = [np.concatenate([beta + ac, beta - ac])[ok]]
    if problem.constraint == "path":
        rx = pz.Vl[:, 0]
        ry = pz.Vl[:, 1]
        d2 = rx * rx + ry * ry
        inside = (d2 <= (r + tol) * (r + tol)) & (d2 > tol * tol)
        parts.append(np.arctan2(ry[inside], rx[inside]))
    ang = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return (ang - (problem.heading - math.pi)) % _TWO_PI - math.pi


def merge_cuts(angles: np.ndarray, atol: float) -> np.ndarray:
    """Sorted cut deviations in (-pi, pi], merged within ``atol`` (rad).

    Cuts closer than ``atol`` (also across pi) are one cut, the first of their run: a cut
    shared by two zones and computed from two edges a few ulps apart stays one cut on every
    CPU.
    """
    a = np.sort(wrap_angle(np.asarray(angles, dtype=float)))
    if a.size < 2:
        return a
    keep = np.ones(a.size, dtype=bool)
    keep[1:] = np.diff(a) > atol
    if a[0] + _TWO_PI - a[-1] <= atol:                 # the first run continues the last
        keep[0] = False
        if not keep.any():
            keep[-1] = True
    return a[keep]


def _directions(problem: DeviationProblem, phi: np.ndarray) -> np.ndarray:
    a = problem.heading + np.asarray(phi, dtype=float)
    return np.stack([np.cos(a), np.sin(a)])                         # (2, T)


def blocked_mask(problem: DeviationProblem, phi: np.ndarray,
                 packed: PackedZones | None = None) -> np.ndarray:
    """``(K, T)`` booleans: packed zone ``k`` blocks deviation ``phi[t]`` in the problem's mode.

    With ``tol`` the problem's tolerance and ``b'`` the offsets from the robot: ``endpoint``
    blocks when ``max_i (n_i . r u - b'_i) < -tol`` (deeper than ``tol`` inside); ``path``
    when some ``s`` in ``[0, r]`` has ``s n_i . u < b'_i - tol`` for every edge (the segment
    meets the zone shrunk by ``tol``). Endpoint-blocked implies path-blocked.
    """
    pz = PackedZones.of(problem) if packed is None else packed
    phi = np.atleast_1d(np.asarray(phi, dtype=float))
    tol = problem.tolerance
    if pz.A.shape[0] == 0:
        return np.zeros((0, phi.size), dtype=bool)
    den = pz.A @ _directions(problem, phi)                            # (E, T)
    r = problem.radius
    if problem.constraint == "endpoint":
        S = r * den - pz.bl[:, None]
        return np.maximum.reduceat(S, pz.starts, axis=0) < -tol
    # path: the interval of s in [0, r] where the segment is inside the shrunk zone
    num = (pz.bl - tol)[:, None]                                      # (E, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    upper = np.where(den > 0.0, ratio, np.inf)
    lower = np.where(den < 0.0, ratio, -np.inf)
    bad = (den == 0.0) & (num <= 0.0)
    hi = np.minimum(np.minimum.reduceat(upper, pz.starts, axis=0), r)
    lo = np.maximum(np.maximum.reduceat(lower, pz.starts, axis=0), 0.0)
    bad_ = np.logical_or.reduceat(bad, pz.starts, axis=0)
    return (lo < hi) & ~bad_


def inside_mask(problem: DeviationProblem, phi: np.ndarray,
                packed: PackedZones | None = None) -> np.ndarray:
    """``(K, T)`` booleans: ``p(phi[t])`` lies in the closed packed zone ``k`` (within the
    problem's tolerance)."""
    pz = PackedZones.of(problem) if packed is None else packed
    phi = np.atleast_1d(np.asarray(phi, dtype=float))
    if pz.A.shape[0] == 0:
        return np.zeros((0, phi.size), dtype=bool)
    S = problem.radius * (pz.A @ _directions(problem, phi)) - pz.bl[:, None]
    return np.maximum.reduceat(S, pz.starts, axis=0) <= problem.tolerance


def _wrap_pi(x: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi] (as :func:`wrap_angle`, arrays only)."""
    w = (x + math.pi) % _TWO_PI - math.pi
    return np.where(w == -math.pi, math.pi, w)


def _pick(problem: DeviationProblem, phis: np.ndarray, ok: np.ndarray) -> int | None:
    """Index of the best admissible candidate, with SPEC §6 tie-breaking.

    Within the problem's angular tolerance ``atol``: nearest the goal direction; among those
    within ``atol`` of the nearest, the smaller ``|phi|`` (within ``atol``), then ``phi > 0``;
    what is still tied goes to the nearest the goal, then the lowest index.
    """
    g = problem.goal_phi
    atol = problem.angle_tolerance
    if g is None:
        dist = np.where(ok, 0.0, np.inf)
    else:
        dist = np.where(ok, np.abs((phis - g + math.pi) % _TWO_PI - math.pi), np.inf)
    best = float(np.min(dist)) if dist.size else math.inf
    if not math.isfinite(best):
        return None
    near = dist <= best + atol
    w = _wrap_pi(phis)
    mag = np.abs(w)
    near &= mag <= float(np.min(mag[near])) + atol
    pos = near & (w > 0.0)
    if pos.any():
        near = pos
    return int(np.argmin(np.where(near, dist, np.inf)))


def solve_reference(problem: DeviationProblem) -> DeviationResult:
    """Solve the deviation problem exactly with numpy (SPEC §6 modes, tried in order).

    The reference implementation: :func:`solve` runs the compiled kernel of
    :mod:`comet_opt.solvers.exact_numba` when numba is installed, and is tested against this
    one (same modes and zones, angles within 1e-12).
    """
    t0 = time.perf_counter()
    pz = PackedZones.of(problem)
    if not blocked_mask(problem, _PHI0, pz).any():          # mode free: no cut needed
        r = problem.radius
        tx = problem.position[0] + r * math.cos(problem.heading)
        ty = problem.position[1] + r * math.sin(problem.heading)
        return DeviationResult("free", 0.0, np.array([tx, ty]), None,
                               math.hypot(tx - problem.goal[0], ty - problem.goal[1]),
                               Certificate(problem), solve_time=time.perf_counter() - t0)
    g = problem.goal_phi
    cuts = cut_angles(problem, pz)
    phis = np.concatenate([[0.0, 0.0 if g is None else g], cuts])
    blocked = blocked_mask(problem, phis, pz)                        # (K, T)
    any_blocked = blocked.any(axis=0)
    mode, zone = "infeasible", None
    best = _pick(problem, phis, ~any_blocked)
    if best is not None:
        mode = "avoid"
    else:
        order = problem.fallback_order()
        if order:
            inside = inside_mask(problem, phis, pz)
            pos = {int(k): i for i, k in enumerate(pz.index)}
            for m in order:
                i = pos[m]
                others = np.delete(blocked, i, axis=0).any(axis=0)
                best = _pick(problem, phis, inside[i] & ~others)
                if best is not None:
                    mode, zone = "fallback", m
                    break
    return _result(problem, mode, None if best is None else float(phis[best]), zone,
                   Certificate(problem, cuts), t0)


def _result(problem: DeviationProblem, mode: str, phi: float | None, zone: int | None,
            cert: Certificate, t0: float, solver: str = "exact") -> DeviationResult:
    if mode == "infeasible" or phi is None:
        return DeviationResult("infeasible", None, None, None, None, cert, solver=solver,
                               solve_time=time.perf_counter() - t0, status="infeasible")
    phi = math.pi if phi <= -math.pi else phi
    a = problem.heading + phi
    r = problem.radius
    tx = problem.position[0] + r * math.cos(a)
    ty = problem.position[1] + r * math.sin(a)
    obj = math.hypot(tx - problem.goal[0], ty - problem.goal[1])
    return DeviationResult(mode, phi, np.array([tx, ty]), zone, obj, cert, solver=solver,
                           solve_time=time.perf_counter() - t0)


def solve(problem: DeviationProblem) -> DeviationResult:
    """Solve the deviation problem exactly (SPEC §6 modes, tried in order).

    Runs the compiled kernel (:mod:`comet_opt.solvers.exact_numba`, extra ``[fast]``) when
    numba is installed, else :func:`solve_reference`; both give the same modes, zones and
    certificate, angles within 1e-12. The first call in a process loads the kernel (numba's
    on-disk cache; :func:`warm_up` does it ahead of time). The compiled path returns an
    :class:`ExactResult`, whose target and certificate are built when first read.
    """
    kernel = _KERNEL[0] if _KERNEL else _kernel()
    if kernel is None:
        return solve_reference(problem)
    t0 = _clock()
    rec = problem.__dict__.get("_record")
    if rec is None:
        rec = record(problem)
    try:
        buf = _LOCAL.scratch             # one per thread: the kernel runs without the GIL
    except AttributeError:
        buf = _LOCAL.scratch = np.empty(_SCRATCH_SIZE)
    mode, phi, zone, n, tx, ty, obj = kernel(rec, buf)
    # attribute stores on a bare instance: the dataclass' __init__ (twelve fields, a fresh
    # extras dict) and the target array and certificate, built here, cost a third of a solve
    res = _new(ExactResult)
    res.mode = _MODE_NAMES[mode]
    res._kernel_out = (problem, mode, n, tx, ty)      # what the lazy fields are built from
    if mode == 3:
        res.phi = res.zone = res.objective = None
        res.status = "infeasible"
    else:
        res.phi = phi
        res.zone = None if zone < 0 else zone
        res.objective = obj
    res.solve_time = _clock() - t0
    return res


class _on_first_read:
    """A field computed by ``build(instance)`` on its first read and stored on the instance,
    whose own value then shadows this descriptor (``functools.cached_property`` without its
    lock, which Python 3.11 takes on every first read: 1 us)."""

    def __init__(self, build):
        self.build = build
        self.name = build.__name__
        self.__doc__ = build.__doc__

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        value = self.build(obj)
        setattr(obj, self.name, value)   # not obj.__dict__: that would build the instance dict
        return value


class ExactResult(DeviationResult):
    """:func:`solve`'s answer: a :class:`~comet_opt.core.problem.DeviationResult` whose
    ``target`` and ``certificate`` (and ``extras``) are built on first read from what the
    kernel returned. A planner reads ``mode`` and ``phi`` only and does not pay for them;
    reading gives what the eager result held (a new float64 array, a :class:`Certificate`
    that recomputes its cuts with the kernel), built from the kernel's own outputs, so a field
    changed before does not alter them. Setting any field works as on the base class.
    """

    @_on_first_read
    def target(self) -> np.ndarray | None:
        _, mode, _, tx, ty = self._kernel_out
        if mode == 3:
            return None
        target = _empty(2)
        target[0] = tx
        target[1] = ty
        return target

    @_on_first_read
    def certificate(self) -> Certificate:
        problem, mode, n, _, _ = self._kernel_out
        return Certificate(problem, None, n if mode else None)

    @_on_first_read
    def extras(self) -> dict:
        return {}


_MODE_NAMES = ("free", "avoid", "fallback", "infeasible")
_KERNEL: list = []
_clock = time.perf_counter
_new = object.__new__
_empty = np.empty
#: The compiled kernel's scratch, one buffer per thread reused between calls; sized for the
#: command line's input limits (1,000 zones, 5,000 edges; pages are touched only as far as a
#: problem needs); a larger problem's scratch is allocated by the kernel itself.
_LOCAL = threading.local()
_SCRATCH_SIZE = 0


def _kernel():
    """The compiled one-problem kernel (:func:`~comet_opt.solvers.exact_numba.solve_scratch`),
    or None when numba is missing (loaded on first use)."""
    global _SCRATCH_SIZE
    if not _KERNEL:
        fn = None
        if importlib.util.find_spec("numba") is not None:
            try:
                from . import exact_numba

                exact_numba.warm_up()
                rec = np.zeros(RECORD_HEAD)
                rec.setflags(write=False)
                _SCRATCH_SIZE = int(exact_numba.scratch_size(1000, 5000))
                fn = exact_numba.record_solver(rec, np.empty(1), exact_numba.solve_scratch)
            except Exception as exc:       # a broken numba install: the reference runs
                warnings.warn(f"compiled exact solver unavailable, using numpy: {exc}",
                              RuntimeWarning, stacklevel=3)
        _KERNEL.append(fn)
    return _KERNEL[0]


def _kernel_cuts(problem: DeviationProblem) -> np.ndarray:
    """The raw cuts the compiled kernel decided ``problem`` with (it is deterministic: a second
    run gives the first one's cuts)."""
    from .exact_numba import solve_record

    rec = record(problem)
    cuts = np.empty(3 * int(rec[10]))
    n = solve_record(rec, cuts)[3]
    return cuts[:n]


def warm_up() -> float:
    """Load (or compile once) the compiled kernels now, so that no solve pays for it; returns
    the seconds taken (0.0 without numba, and when they are loaded already)."""
    t0 = time.perf_counter()
    loaded = bool(_KERNEL)
    _kernel()
    return 0.0 if loaded else time.perf_counter() - t0


@dataclass
class Certificate:
    """What anyone needs to re-check an exact answer.

    ``cuts`` are the sorted deviations where some zone's blocked set may begin or end. Between
    two consecutive cuts no zone changes state, so the blocked intervals of every zone and the
    free intervals follow from one test per arc and one per cut.
    """

    problem: DeviationProblem = field(repr=False)
    raw_cuts: np.ndarray | None = field(default=None, repr=False)
    #: ``raw_cuts[:n_cuts]`` are the cuts; without ``raw_cuts``, the compiled kernel's
    #: ``n_cuts`` cuts of the problem, computed again on first access (:func:`solve`)
    n_cuts: int | None = field(default=None, repr=False)

    @cached_property
    def cuts(self) -> np.ndarray:
        """Sorted cut deviations in (-pi, pi], merged within the problem's angular tolerance
        (:func:`merge_cuts`; computed on first access)."""
        raw = self.raw_cuts
        if raw is None:
            if self.n_cuts is None:
                raw = cut_angles(self.problem)
            else:
                raw = self.raw_cuts = _kernel_cuts(self.problem)
        elif self.n_cuts is not None:
            raw = raw[:self.n_cuts]
        if raw.size == 0:
            return raw
        return merge_cuts(raw, self.problem.angle_tolerance)

    @cached_property
    def _arcs(self):
        cuts = self.cuts
        if cuts.size == 0:
            mids = np.array([0.0])
        else:
            nxt = np.append(cuts[1:], cuts[0] + _TWO_PI)
            mids = wrap_angle(0.5 * (cuts + nxt))
        pz = PackedZones.of(self.problem)
        on_arc = blocked_mask(self.problem, mids, pz)
        at_cut = blocked_mask(self.problem, cuts, pz)
        return pz, on_arc, at_cut

    def blocked_intervals(self) -> list[list[tuple[float, float]]]:
        """Per zone (problem order), open intervals ``(lo, hi)`` of blocked deviations.

        An interval may wrap through pi (then ``lo > hi``); ``(-pi, pi)`` with no cut means
        the whole circle.
        """
        pz, on_arc, _ = self._arcs
        out: list[list[tuple[float, float]]] = [[] for _ in self.problem.zones]
        for i, k in enumerate(pz.index):
            out[int(k)] = self._runs(on_arc[i], np.zeros(self.cuts.size, bool))
        return out

    def free_intervals(self) -> list[tuple[float, float]]:
        """Closed intervals ``[lo, hi]`` of deviations no zone blocks (``lo == hi``: a point)."""
        _, on_arc, at_cut = self._arcs
        arc_free = ~on_arc.any(axis=0)
        cut_free = ~at_cut.any(axis=0) if self.cuts.size else np.zeros(0, bool)
        return self._runs(arc_free, cut_free, closed=True)

    def _runs(self, arc_on, cut_on, closed=False):
        """Merge arcs (and cut points when ``closed``) that are "on" into intervals."""
        cuts = self.cuts
        n = cuts.size
        if n == 0:
            return [(-math.pi, math.pi)] if arc_on[0] else []
        if arc_on.all() and (not closed or cut_on.all()):
            return [(-math.pi, math.pi)]
        # walk the circle starting just after an "off" element
        items = []  # sequence of (kind, index): cut j then arc j (arc j follows cut j)
        for j in range(n):
            items.append(("cut", j))
            items.append(("arc", j))
        def on(item):
            kind, j = item
            return bool(arc_on[j]) if kind == "arc" else (closed and bool(cut_on[j]))
        start = next(i for i, it in enumerate(items) if not on(it))
        seq = items[start + 1:] + items[:start + 1]
        runs, cur = [], None
        for it in seq:
            if on(it):
                cur = [it, it] if cur is None else [cur[0], it]
            elif cur is not None:
                runs.append(cur)
                cur = None
        if cur is not None:
            runs.append(cur)
        out = []
        for first, last in runs:
            lo = cuts[first[1]]                         # an arc starts at its cut
            hi = cuts[(last[1] + 1) % n] if last[0] == "arc" else cuts[last[1]]
            out.append((float(lo), float(hi)))
        return out

    def to_json(self) -> dict:
        return {"cuts": self.cuts.tolist(), "free_intervals": self.free_intervals(),
                "blocked_intervals": self.blocked_intervals()}


@dataclass
class Verification:
    """Outcome of :func:`verify`: ``ok`` and the individual checks with messages."""

    ok: bool
    checks: dict[str, bool]
    messages: list[str]

    def __bool__(self) -> bool:
        return self.ok


def _shapely_blocked(problem: DeviationProblem, phi: np.ndarray, tol: float) -> np.ndarray:
    """Independent admissibility test with shapely: (Z, T) booleans, zone blocks phi[t]."""
    pts = problem.point(np.atleast_1d(phi))
    out = np.zeros((len(problem.zones), pts.shape[0]), dtype=bool)
    for k, z in enumerate(problem.zones):
        if not z.has_interior:
            continue
        core = z.shape.buffer(-tol, join_style="mitre")
        if core.is_empty:
            continue
        if problem.constraint == "endpoint":
            out[k] = shapely.contains_xy(core, pts[:, 0], pts[:, 1])
        else:
            segs = shapely.linestrings(
                np.stack([np.broadcast_to(problem.position, pts.shape), pts], axis=1))
            out[k] = shapely.intersects(core, segs)
    return out


def _shapely_inside(problem: DeviationProblem, k: int, phi: np.ndarray, tol: float):
    pts = problem.point(np.atleast_1d(phi))
    grown = problem.zones[k].shape.buffer(tol, join_style="mitre")
    return shapely.contains_xy(grown, pts[:, 0], pts[:, 1])


class _Checks:
    """The named checks of one :func:`verify` call and their messages."""

    def __init__(self) -> None:
        self.checks: dict[str, bool] = {}
        self.messages: list[str] = []

    def __call__(self, name: str, cond, msg: str) -> None:
        self.checks[name] = bool(cond)
        if not cond:
            self.messages.append(f"{name}: {msg}")

    def outcome(self, ok: bool = True) -> Verification:
        return Verification(ok and all(self.checks.values()), self.checks, self.messages)


@dataclass
class _Evidence:
    """What every stage of :func:`verify` reads: the closed-form free intervals (from the
    cuts), the brute-force probes and which of them shapely finds blocked."""

    problem: DeviationProblem
    tol: float
    cuts: np.ndarray
    free: list[tuple[float, float]]
    probe: np.ndarray
    probe_blocked: np.ndarray

    @classmethod
    def gather(cls, problem: DeviationProblem, tol: float, probes: int) -> _Evidence:
        cuts = cut_angles(problem, PackedZones.of(problem))
        free = Certificate(problem, cuts).free_intervals()
        probe = np.linspace(-math.pi, math.pi, probes, endpoint=False)
        return cls(problem, tol, cuts, free, probe,
                   _shapely_blocked(problem, probe, tol).any(axis=0))

    def blocked(self, phi, grow: float = 1.0) -> np.ndarray:
        """Shapely's blocked flags per zone of ``phi`` with zones shrunk by ``grow * tol``."""
        return _shapely_blocked(self.problem, np.atleast_1d(np.asarray(phi, float)),
                                grow * self.tol)

    def best_objective(self, phis) -> float | None:
        if len(phis) == 0:
            return None
        return float(np.min(self.problem.objective(np.asarray(phis, dtype=float))))

    def fallback_feasible(self, j: int, probe_blocked_zones: np.ndarray) -> np.ndarray:
        """Probes strictly inside zone ``j`` that no other zone blocks."""
        oth = [k for k in range(len(self.problem.zones)) if k != j]
        return _shapely_inside(self.problem, j, self.probe, -self.tol) & \
            ~probe_blocked_zones[oth].any(axis=0)


def _check_certificate(ev: _Evidence, check: _Checks) -> None:
    """The free intervals are confirmed by shapely at their ends and midpoints."""
    ends = np.array([x for iv in ev.free for x in iv])
    if ends.size:
        mids = np.array([wrap_angle(lo + ((hi - lo) % _TWO_PI if hi != lo else 0.0) / 2)
                         for lo, hi in ev.free])
        check("certificate_free", not ev.blocked(np.concatenate([ends, mids])).any(),
              "a free interval contains a blocked angle")
    else:
        check("certificate_free", ev.probe_blocked.all(), "no free interval, but a probe is free")


def _check_free(ev: _Evidence, result: DeviationResult, check: _Checks) -> Verification:
    check("free_phi", result.phi is not None and abs(result.phi) <= 1e-9, "phi must be 0")
    check("free_admissible", not ev.blocked([0.0]).any(), "phi = 0 is blocked")
    return check.outcome()


def _check_avoid(ev: _Evidence, result: DeviationResult, check: _Checks) -> Verification:
    """Admissible, consistent, and no better than the best free interval end (or the goal
    direction when it is free) and the best free probe."""
    problem, tol = ev.problem, ev.tol
    cands = [x for iv in ev.free for x in iv]
    g = problem.goal_phi
    if g is not None and not ev.blocked([g], -1.0).any():
        cands.append(g)
    best_free = ev.best_objective(cands)
    best_probe = ev.best_objective(ev.probe[~ev.probe_blocked])
    check("avoid_phi", result.phi is not None, "phi is null")
    if result.phi is None:
        return check.outcome()
    obj = float(problem.objective(result.phi))
    check("avoid_admissible", not ev.blocked([result.phi]).any(), "returned point is blocked")
    check("avoid_objective_consistent",
          result.objective is None or abs(result.objective - obj) <= tol,
          "objective does not match the point")
    if best_free is not None:
        check("avoid_optimal", obj <= best_free + tol,
              f"objective {obj:.9g} worse than a free interval end {best_free:.9g}")
    if best_probe is not None:
        check("avoid_probe", obj <= best_probe + tol,
              f"objective {obj:.9g} worse than a probed angle {best_probe:.9g}")
    return check.outcome()


def _check_fallback(ev: _Evidence, result: DeviationResult, check: _Checks) -> Verification:
    """In the chosen candidate, blocked by no other zone; no earlier candidate feasible; no
    better probe and no better exact candidate (cuts and goal direction)."""
    problem, tol = ev.problem, ev.tol
    order = problem.fallback_order()
    m = result.zone
    check("fallback_zone", m in order, f"zone {m} is not a fallback candidate")
    if m not in order or result.phi is None:
        return check.outcome(False)
    obj = float(problem.objective(result.phi))
    others = [k for k in range(len(problem.zones)) if k != m]
    check("fallback_inside", _shapely_inside(problem, m, np.array([result.phi]), tol)[0],
          "target is not in the fallback zone")
    check("fallback_admissible", not ev.blocked([result.phi])[others].any(),
          "target blocked by another zone")
    pb = ev.blocked(ev.probe)
    for j in order[: order.index(m)]:
        check(f"fallback_earlier_{j}", not ev.fallback_feasible(j, pb).any(),
              f"less cohesive zone {j} has a feasible target")
    feas = ev.fallback_feasible(m, pb)
    if feas.any():
        bp = float(problem.objective(ev.probe[feas]).min())
        check("fallback_probe", obj <= bp + tol,
              f"objective {obj:.9g} worse than a probed angle {bp:.9g}")
    g = problem.goal_phi
    cand = np.concatenate([ev.cuts, [] if g is None else [g]])
    if cand.size:
        ok = _shapely_inside(problem, m, cand, -tol) & ~ev.blocked(cand, -1.0)[others].any(axis=0)
        if ok.any():
            bc = float(problem.objective(cand[ok]).min())
            check("fallback_optimal", obj <= bc + tol,
                  f"objective {obj:.9g} worse than a cut {bc:.9g}")
    return check.outcome()


def _check_infeasible(ev: _Evidence, check: _Checks) -> Verification:
    pb = ev.blocked(ev.probe, -1.0)
    for j in ev.problem.fallback_order():
        check(f"infeasible_zone_{j}", not ev.fallback_feasible(j, pb).any(),
              f"zone {j} has a feasible fallback target")
    return check.outcome()


def verify(problem: DeviationProblem, result: DeviationResult, tol: float = 1e-6,
           probes: int = 3600) -> Verification:
    """Re-check a result's admissibility and optimality, independently of the solver.

    Admissibility is tested with shapely on the returned point (or segment). Optimality is
    checked against the objective at both ends of every free interval (and at the goal
    direction when it is free), where the free intervals come from the closed-form cuts and are
    themselves confirmed with shapely at their ends and midpoints; ``probes`` equally spaced
    angles add a brute-force check. ``tol`` is in metres (objective and geometry); zones are
    shrunk by ``tol`` for the admissibility of an answer and grown by it where the check asks
    whether a stage is really empty, so ``tol`` must stay well below the thinnest zone's width
    (with ``tol`` near that width a correct fallback or infeasible answer can be refuted).

    Steps: gather the evidence (:class:`_Evidence`), confirm the certificate, then the checks
    of the answer's mode; ``free`` needs only its own, every other mode first shows that
    ``phi = 0`` is blocked, and ``fallback`` and ``infeasible`` that ``avoid`` has no answer.
    """
    if not isinstance(problem, DeviationProblem) or not isinstance(result, DeviationResult):
        raise ProblemError("problem, result: expected a DeviationProblem and a DeviationResult")
    if not 0 < real_number(tol, "tol", ProblemError) < math.inf:      # tol <= 0 is refused
        raise ProblemError(f"tol: must be a finite number > 0 (m), got {tol!r}")
    check = _Checks()
    ev = _Evidence.gather(problem, tol, probes)
    _check_certificate(ev, check)
    mode = result.mode
    if mode == "free":
        return _check_free(ev, result, check)
    check("not_free", ev.blocked([0.0], -1.0).any(),
          f"mode {mode!r} but the current trajectory enters no zone")
    if mode == "avoid":
        return _check_avoid(ev, result, check)
    check("no_avoid", not ev.free and ev.probe_blocked.all(),
          "an unblocked deviation exists, so avoid mode applies")
    if mode == "fallback":
        return _check_fallback(ev, result, check)
    if mode == "infeasible":
        return _check_infeasible(ev, check)
    check("mode", False, f"unknown mode {mode!r}")
    return check.outcome(False)
