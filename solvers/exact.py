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

import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely

from comet_opt.core.params import real_number
from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError, wrap_angle

__all__ = ["solve", "Certificate", "Verification", "verify", "blocked_mask", "inside_mask",
           "cut_angles", "PackedZones"]

_TWO_PI = 2.0 * math.pi
_PHI0 = np.zeros(1)


@dataclass(frozen=True)
class PackedZones:
    """All edges of all zones with interior, stacked for vectorised tests."""

    A: np.ndarray        # (E, 2) unit outward normals
    b: np.ndarray        # (E,)
    V: np.ndarray        # (E, 2) edge start vertices
    W: np.ndarray        # (E, 2) edge end vertices
    starts: np.ndarray   # (K,) first edge of each packed zone
    index: np.ndarray    # (K,) zone index in the problem

    @cached_property
    def polar(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per edge: normal angle ``beta``, unit tangent ``T`` (CCW), ``T . V`` and length."""
        beta = np.arctan2(self.A[:, 1], self.A[:, 0])
        T = np.stack([-self.A[:, 1], self.A[:, 0]], axis=1)
        tV = np.einsum("ij,ij->i", T, self.V)
        L = np.hypot(self.W[:, 0] - self.V[:, 0], self.W[:, 1] - self.V[:, 1])
        return beta, T, tV, L

    @classmethod
    def of(cls, problem: DeviationProblem) -> PackedZones:
        cached = problem.__dict__.get("_packed")
        if cached is not None:
            return cached
        A, b, V, W, starts, index = [], [], [], [], [], []
        n = 0
        for k, z in enumerate(problem.zones):
            if not z.has_interior:
                continue
            starts.append(n)
            index.append(k)
            A.append(z.A)
            b.append(z.b)
            V.append(z.vertices)
            W.append(np.roll(z.vertices, -1, axis=0))
            n += z.A.shape[0]
        if n:
            packed = cls(np.concatenate(A), np.concatenate(b), np.concatenate(V),
                         np.concatenate(W), np.asarray(starts), np.asarray(index))
        else:
            e = np.zeros((0, 2))
            packed = cls(e, np.zeros(0), e, e, np.zeros(0, int), np.zeros(0, int))
        object.__setattr__(problem, "_packed", packed)  # frozen dataclass: cache by hand
        return packed


def _tol(problem: DeviationProblem) -> float:
    return 1e-9 * problem.scale


def cut_angles(problem: DeviationProblem, packed: PackedZones | None = None) -> np.ndarray:
    """All cut angles as deviations ``phi`` (unsorted, possibly repeated, in [-pi, pi)).

    Edge ``i`` (unit outward normal ``n_i = (cos beta_i, sin beta_i)``, offset ``b_i``) meets the
    circle where ``n_i . (c + r u(psi)) = b_i``, i.e. ``psi = beta_i +- arccos(s_i)`` with
    ``s_i = (b_i - n_i . c) / r``; such a point lies on the edge when its coordinate along the
    edge, ``T_i . (c - V_i) +- r sqrt(1 - s_i^2)``, is in ``[0, L_i]``.
    """
    pz = PackedZones.of(problem) if packed is None else packed
    if pz.A.shape[0] == 0:
        return np.zeros(0)
    beta, T, tV, L = pz.polar
    c = problem.position
    r = problem.radius
    s = (pz.b - pz.A @ c) / r
    hit = np.abs(s) <= 1.0
    ac = np.arccos(np.clip(s, -1.0, 1.0))
    w = r * np.sqrt(np.maximum(1.0 - s * s, 0.0))
    tc = T @ c - tV
    tp = tc + w
    tn = tc - w
    ok = np.concatenate([hit & (tp >= -1e-12) & (tp <= L + 1e-12),
                         hit & (tn >= -1e-12) & (tn <= L + 1e-12)])
    parts = [np.concatenate([beta + ac, beta - ac])[ok]]
    if problem.constraint == "path":
        rx = pz.V[:, 0] - c[0]
        ry = pz.V[:, 1] - c[1]
        d2 = rx * rx + ry * ry
        inside = (d2 <= r * r * (1 + 1e-12)) & (d2 > 1e-24)
        parts.append(np.arctan2(ry[inside], rx[inside]))
    ang = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return (ang - (problem.heading - math.pi)) % _TWO_PI - math.pi


def blocked_mask(problem: DeviationProblem, phi: np.ndarray,
                 packed: PackedZones | None = None) -> np.ndarray:
    """``(K, T)`` booleans: packed zone ``k`` blocks deviation ``phi[t]`` in the problem's mode."""
    pz = PackedZones.of(problem) if packed is None else packed
    phi = np.asarray(phi, dtype=float)
    tol = _tol(problem)
    if pz.A.shape[0] == 0:
        return np.zeros((0, phi.size), dtype=bool)
    if problem.constraint == "endpoint":
        a = phi + problem.heading
        r = problem.radius
        P = np.empty((2, phi.size))
        P[0] = problem.position[0] + r * np.cos(a)
        P[1] = problem.position[1] + r * np.sin(a)
        S = pz.A @ P - pz.b[:, None]                                  # (E, T)
        return np.maximum.reduceat(S, pz.starts, axis=0) < -tol
    # path: does the segment c + s u, s in [0, r], meet the open zone?
    a = problem.heading + phi
    U = np.stack([np.cos(a), np.sin(a)])                              # (2, T)
    num = (pz.b - pz.A @ problem.position)[:, None]                   # (E, 1)
    den = pz.A @ U                                                    # (E, T)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    tiny = 1e-15
    upper = np.where(den > tiny, ratio, np.inf)
    lower = np.where(den < -tiny, ratio, -np.inf)
    bad = (np.abs(den) <= tiny) & (num <= tol)
    U_ = np.minimum(np.minimum.reduceat(upper, pz.starts, axis=0), problem.radius)
    L_ = np.maximum(np.maximum.reduceat(lower, pz.starts, axis=0), 0.0)
    bad_ = np.logical_or.reduceat(bad, pz.starts, axis=0)
    return (U_ - L_ > tol) & ~bad_


def inside_mask(problem: DeviationProblem, phi: np.ndarray,
                packed: PackedZones | None = None) -> np.ndarray:
    """``(K, T)`` booleans: ``p(phi[t])`` lies in the closed packed zone ``k``."""
    pz = PackedZones.of(problem) if packed is None else packed
    if pz.A.shape[0] == 0:
        return np.zeros((0, np.size(phi)), dtype=bool)
    P = problem.point(np.asarray(phi, dtype=float))
    S = pz.A @ P.T - pz.b[:, None]
    return np.maximum.reduceat(S, pz.starts, axis=0) <= _tol(problem)


def _pick(problem: DeviationProblem, phis: np.ndarray, ok: np.ndarray) -> int | None:
    """Index of the best admissible candidate, with SPEC §6 tie-breaking."""
    g = problem.goal_phi
    if g is None:
        dist = np.where(ok, 0.0, np.inf)
    else:
        dist = np.where(ok, np.abs((phis - g + math.pi) % _TWO_PI - math.pi), np.inf)
    i = int(np.argmin(dist))
    best = dist[i]
    if not math.isfinite(best):
        return None
    near = np.flatnonzero(dist <= best + 1e-12)
    if near.size == 1:
        return i
    sc = phis[near]
    mag = np.round(np.abs((sc + math.pi) % _TWO_PI - math.pi), 12)
    # smaller |phi| first, then phi > 0
    order = np.lexsort((sc <= 0, mag))
    return int(near[order[0]])


def solve(problem: DeviationProblem) -> DeviationResult:
    """Solve the deviation problem exactly (SPEC §6 modes, tried in order)."""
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
    best = None
    if not any_blocked[0]:
        mode, best = "free", 0
    else:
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
    cert = Certificate(problem, cuts)
    dt = time.perf_counter() - t0
    if mode == "infeasible":
        return DeviationResult("infeasible", None, None, None, None, cert, solve_time=dt,
                               status="infeasible")
    phi = float(phis[best])
    phi = math.pi if phi <= -math.pi else phi
    a = problem.heading + phi
    r = problem.radius
    tx = problem.position[0] + r * math.cos(a)
    ty = problem.position[1] + r * math.sin(a)
    obj = math.hypot(tx - problem.goal[0], ty - problem.goal[1])
    return DeviationResult(mode, phi, np.array([tx, ty]), zone, obj, cert, solve_time=dt)


@dataclass
class Certificate:
    """What anyone needs to re-check an exact answer.

    ``cuts`` are the sorted deviations where some zone's blocked set may begin or end. Between
    two consecutive cuts no zone changes state, so the blocked intervals of every zone and the
    free intervals follow from one test per arc and one per cut.
    """

    problem: DeviationProblem = field(repr=False)
    raw_cuts: np.ndarray | None = field(default=None, repr=False)

    @cached_property
    def cuts(self) -> np.ndarray:
        """Sorted, de-duplicated cut deviations in (-pi, pi] (computed on first access)."""
        raw = cut_angles(self.problem) if self.raw_cuts is None else self.raw_cuts
        if raw.size == 0:
            return raw
        return np.unique(np.round(wrap_angle(raw), 15))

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
    """
    if not isinstance(problem, DeviationProblem) or not isinstance(result, DeviationResult):
        raise ProblemError("problem, result: expected a DeviationProblem and a DeviationResult")
    if not 0 < real_number(tol, "tol", ProblemError) < math.inf:      # tol <= 0 is refused
        raise ProblemError(f"tol: must be a finite number > 0 (m), got {tol!r}")
    checks: dict[str, bool] = {}
    msgs: list[str] = []

    def check(name, cond, msg):
        checks[name] = bool(cond)
        if not cond:
            msgs.append(f"{name}: {msg}")

    pz = PackedZones.of(problem)
    cuts = cut_angles(problem, pz)
    cert = Certificate(problem, cuts)
    free = cert.free_intervals()
    probe = np.linspace(-math.pi, math.pi, probes, endpoint=False)
    probe_blocked = _shapely_blocked(problem, probe, tol).any(axis=0)
    g = problem.goal_phi
    # free intervals confirmed by shapely at ends and midpoints (with the tolerance)
    ends = np.array([x for iv in free for x in iv])
    if ends.size:
        mids = np.array([wrap_angle(lo + ((hi - lo) % _TWO_PI if hi != lo else 0.0) / 2)
                         for lo, hi in free])
        check("certificate_free", not _shapely_blocked(problem, np.concatenate([ends, mids]),
                                                       tol).any(),
              "a free interval contains a blocked angle")
    else:
        check("certificate_free", probe_blocked.all(), "no free interval, but a probe is free")

    def candidates_value(ok_phis):
        if not ok_phis:
            return None
        return float(np.min(problem.objective(np.array(ok_phis))))

    free_blocked_0 = _shapely_blocked(problem, np.array([0.0]), tol).any()
    phi0_blocked = _shapely_blocked(problem, np.array([0.0]), -tol).any()
    mode = result.mode
    if mode == "free":
        check("free_phi", result.phi is not None and abs(result.phi) <= 1e-9, "phi must be 0")
        check("free_admissible", not free_blocked_0, "phi = 0 is blocked")
        return Verification(all(checks.values()), checks, msgs)
    check("not_free", phi0_blocked or mode == "free",
          f"mode {mode!r} but the current trajectory enters no zone")
    # best free value: ends of free intervals, goal direction if inside one
    cands = [x for iv in free for x in iv]
    if g is not None and not _shapely_blocked(problem, np.array([g]), -tol).any():
        cands.append(g)
    best_free = candidates_value(cands)
    probe_free = probe[~probe_blocked]
    best_probe = candidates_value(list(probe_free))
    if mode == "avoid":
        ok_phi = result.phi is not None
        check("avoid_phi", ok_phi, "phi is null")
        if ok_phi:
            obj = float(problem.objective(result.phi))
            check("avoid_admissible",
                  not _shapely_blocked(problem, np.array([result.phi]), tol).any(),
                  "returned point is blocked")
            check("avoid_objective_consistent",
                  result.objective is None or abs(result.objective - obj) <= tol,
                  "objective does not match the point")
            if best_free is not None:
                check("avoid_optimal", obj <= best_free + tol,
                      f"objective {obj:.9g} worse than a free interval end {best_free:.9g}")
            if best_probe is not None:
                check("avoid_probe", obj <= best_probe + tol,
                      f"objective {obj:.9g} worse than a probed angle {best_probe:.9g}")
        return Verification(all(checks.values()), checks, msgs)
    # fallback and infeasible: avoid must have no solution
    check("no_avoid", not free and probe_blocked.all(),
          "an unblocked deviation exists, so avoid mode applies")
    order = problem.fallback_order()
    if mode == "fallback":
        m = result.zone
        check("fallback_zone", m in order, f"zone {m} is not a fallback candidate")
        if m not in order or result.phi is None:
            return Verification(False, checks, msgs)
        obj = float(problem.objective(result.phi))
        others = [k for k in range(len(problem.zones)) if k != m]
        bl = _shapely_blocked(problem, np.array([result.phi]), tol)
        check("fallback_inside", _shapely_inside(problem, m, np.array([result.phi]), tol)[0],
              "target is not in the fallback zone")
        check("fallback_admissible", not bl[others].any(), "target blocked by another zone")
        # earlier candidates must have no feasible point (probe), this one no better probe
        pb = _shapely_blocked(problem, probe, tol)
        for j in order[: order.index(m)]:
            oth = [k for k in range(len(problem.zones)) if k != j]
            feas = _shapely_inside(problem, j, probe, -tol) & ~pb[oth].any(axis=0)
            check(f"fallback_earlier_{j}", not feas.any(),
                  f"less cohesive zone {j} has a feasible target")
        oth = pb[others].any(axis=0)
        feas = _shapely_inside(problem, m, probe, -tol) & ~oth
        if feas.any():
            bp = float(problem.objective(probe[feas]).min())
            check("fallback_probe", obj <= bp + tol,
                  f"objective {obj:.9g} worse than a probed angle {bp:.9g}")
        # the exact candidates: cuts and goal, with independent shapely tests
        cand = np.concatenate([cuts, [] if g is None else [g]])
        if cand.size:
            ok = _shapely_inside(problem, m, cand, -tol) & \
                ~_shapely_blocked(problem, cand, -tol)[others].any(axis=0)
            if ok.any():
                bc = float(problem.objective(cand[ok]).min())
                check("fallback_optimal", obj <= bc + tol,
                      f"objective {obj:.9g} worse than a cut {bc:.9g}")
        return Verification(all(checks.values()), checks, msgs)
    if mode == "infeasible":
        pb = _shapely_blocked(problem, probe, -tol)
        for j in order:
            oth = [k for k in range(len(problem.zones)) if k != j]
            feas = _shapely_inside(problem, j, probe, -tol) & ~pb[oth].any(axis=0)
            check(f"infeasible_zone_{j}", not feas.any(),
                  f"zone {j} has a feasible fallback target")
        return Verification(all(checks.values()), checks, msgs)
    check("mode", False, f"unknown mode {mode!r}")
    return Verification(False, checks, msgs)
