"""The SPEC §6 stage sequence shared by every constrained-program deviation solver.

A program solver (``miqcp``, ``nlp-*``, ``qp-*``) does not ask the exact solver anything. It
runs the modes of SPEC §6 in order and decides each stage with its own program:

1. ``free``: the program's own constraints evaluated at ``p(0)`` (a point test, no search);
2. ``avoid`` (eqs. 15-16): minimise ``|p - g|^2`` with ``p`` outside every zone;
3. ``fallback`` (eqs. 17-18): for each candidate ``Z_m`` in :meth:`fallback_order`, minimise
   ``|p - g|^2`` with ``p`` in the closed ``Z_m`` and outside every other zone;
4. ``infeasible``: every stage was proven infeasible (or, for local methods, none was solved).

Each stage returns a :class:`StageOutcome`; :func:`run_stages` turns the sequence into one
:class:`DeviationResult`. A stage that fails without a proof (time limit, numerical trouble)
stops the sequence with mode ``infeasible`` and the failure as status: the planner then stops or
slows down, which is the safe reading of "no admissible deviation known".

Blocking tests (closed zones, the boundary does not block, SPEC §6), written the way the
programs write them:

* endpoint: ``p`` is outside the open zone iff ``max_i (A_i p - b_i) >= 0``;
* path: the segment ``[c, p]`` misses the open zone iff a line separates them; by the
  separating-axis argument for two convex polygons the line can be taken through an edge of
  one of them, so iff (a) some edge ``i`` has ``A_i c >= b_i`` and ``A_i p >= b_i``, or (b) every
  zone vertex ``v`` lies on one side of the line through ``c`` and ``p``:
  ``(p - c) x (v - c) >= 0`` for all ``v`` (left), or ``<= 0`` for all ``v`` (right). Both
  cross products are linear in ``p``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError, wrap_angle

__all__ = ["Stage", "StageOutcome", "stages", "run_stages", "cross", "point_violation",
           "segment_violation", "stage_violation", "phi_blocked", "FAILURE_STATUSES",
           "admissible_mask", "AngularBound", "angular_bound", "settings_of"]

#: Statuses that end the stage sequence without an answer (no proof either way).
FAILURE_STATUSES = ("time_limit", "iteration_limit", "numerical_error", "error")


def settings_of(cls, settings: dict[str, Any], solver: str):
    """``cls(**settings)`` for a settings dataclass, an unknown key being a
    :class:`~comet_opt.core.errors.ProblemError` that names it (and the closest field)."""
    from dataclasses import fields

    from comet_opt.core.params import did_you_mean

    known = [f.name for f in fields(cls) if f.init]
    for key in settings:
        if key not in known:
            raise ProblemError(f"{key}: not a setting of {solver} (known: {', '.join(known)})"
                               f"{did_you_mean(key, known)}")
    return cls(**settings)


@dataclass(frozen=True)
class Stage:
    """One stage of SPEC §6: ``avoid`` (``zone is None``) or ``fallback`` into ``zone``.

    ``others`` are the zones (with interior) the target must not be blocked by.
    """

    kind: str
    zone: int | None
    others: tuple[int, ...]


@dataclass
class StageOutcome:
    """What a program returned for one stage.

    ``status`` is ``optimal`` (proven), ``feasible`` (a point, optimality not proven),
    ``infeasible`` (proven), ``local_infeasible`` (no point found by a local method or an
    incomplete selection: not a proof) or one of :data:`FAILURE_STATUSES`. ``point`` is the
    target when one was found.
    """

    status: str
    point: np.ndarray | None = None
    iterations: int | None = None
    backend_time: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)


def stages(problem: DeviationProblem) -> list[Stage]:
    """The ``avoid`` stage followed by one ``fallback`` stage per candidate (SPEC §6).

    Duplicate zones are merged here, before any program is built
    (:attr:`~comet_opt.core.problem.DeviationProblem.zone_classes`): a stage lists one zone per
    class of identical hulls, so 1,000 copies of a zone cost one zone's constraints. The answer
    is unchanged: a copy blocks what its original blocks; a candidate with a copy (the class
    has two or more zones) must also avoid that copy's interior, so its class stays in
    ``others``; later candidates of an already tried class have the same feasible set and are
    not tried again.
    """
    cls = problem.zone_classes
    size: dict[int, int] = {}
    for k, z in enumerate(problem.zones):
        if z.has_interior:
            size[cls[k]] = size.get(cls[k], 0) + 1
    real = tuple(sorted(size))
    out = [Stage("avoid", None, real)]
    tried: set[int] = set()
    for m in problem.fallback_order():
        c = cls[m]
        if c in tried:
            continue
        tried.add(c)
        others = real if size[c] >= 2 else tuple(k for k in real if k != c)
        out.append(Stage("fallback", m, others))
    return out


def cross(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """2-D cross product ``u x w = u_x w_y - u_y w_x`` (broadcasting)."""
    u = np.asarray(u, float)
    w = np.asarray(w, float)
    return u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]


def point_violation(A: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """How deep ``p`` lies in the open zone ``{A z < b}`` (m): ``max(0, -max_i(A_i p - b_i))``."""
    return max(0.0, -float(np.max(A @ p - b)))


def segment_violation(A: np.ndarray, b: np.ndarray, V: np.ndarray, c: np.ndarray,
                      p: np.ndarray) -> float:
    """How far the segment ``[c, p]`` is from missing the open zone (0 when it misses).

    The smallest violation over the separating options of the module docstring: an edge
    (both ends on its outer side) or the line through ``c`` and ``p`` (all vertices on one
    side, the cross product normalised by ``|p - c|`` to metres).
    """
    edge = np.maximum(0.0, -np.minimum(A @ c - b, A @ p - b))
    best = float(edge.min()) if edge.size else math.inf
    d = p - c
    n = float(np.hypot(*d))
    if n > 0.0:
        s = cross(d, V - c) / n
        best = min(best, max(0.0, -float(s.min())), max(0.0, float(s.max())))
    return best


def zone_violation(problem: DeviationProblem, k: int, p: np.ndarray) -> float:
    """Violation of "zone ``k`` does not block target ``p``" in the problem's mode (m)."""
    z = problem.zones[k]
    if not z.has_interior:
        return 0.0
    if problem.constraint == "endpoint":
        return point_violation(z.A, z.b, p)
    return segment_violation(z.A, z.b, z.vertices, problem.position, p)


def stage_violation(problem: DeviationProblem, stage: Stage, p: np.ndarray) -> float:
    """Largest constraint violation (m) of target ``p`` in ``stage``."""
    v = 0.0
    for k in stage.others:
        v = max(v, zone_violation(problem, k, p))
    if stage.zone is not None:
        z = problem.zones[stage.zone]
        v = max(v, float(np.max(z.A @ p - z.b)), 0.0)
    return v


def phi_blocked(problem: DeviationProblem, phi: float, tol: float | None = None) -> bool:
    """True when some zone blocks ``p(phi)`` by more than ``tol`` (default: the problem's
    :attr:`~comet_opt.core.problem.DeviationProblem.tolerance`); one zone per class of
    duplicates is tested."""
    tol = problem.tolerance if tol is None else tol
    p = problem.point(phi)
    cls = problem.zone_classes
    return any(zone_violation(problem, k, p) > tol for k in range(len(problem.zones))
               if cls[k] == k)


def _phi_of(problem: DeviationProblem, p: np.ndarray) -> float:
    d = p - problem.position
    if float(np.hypot(*d)) <= problem.tolerance:
        return 0.0
    return wrap_angle(math.atan2(d[1], d[0]) - problem.heading)


def _tie_break(problem: DeviationProblem, stage: Stage, phi: float) -> float:
    """SPEC §6 ties: the mirror of ``phi`` about the goal direction has the same objective;
    when it is admissible too, keep the smaller ``|phi|``, then ``phi > 0``."""
    g = problem.goal_phi
    if g is None:
        return phi
    mirror = wrap_angle(2.0 * g - phi)
    if abs(wrap_angle(mirror - phi)) <= 1e-9:
        return phi
    # admissible at least as well as the answer itself (local solvers stop ~1e-7 m inside)
    tol = max(problem.tolerance, stage_violation(problem, stage, problem.point(phi)))
    if stage_violation(problem, stage, problem.point(mirror)) > tol:
        return phi
    am, ap = abs(mirror), abs(phi)              # ties within 1e-9 rad, as local solvers reach
    if am < ap - 1e-9 or (abs(am - ap) <= 1e-9 and mirror > 0.0 >= phi):
        return mirror
    return phi


def run_stages(problem: DeviationProblem, solver: str,
               solve_stage: Callable[[Stage], StageOutcome], *, on_circle: bool = True,
               extras: dict[str, Any] | None = None) -> DeviationResult:
    """Run the SPEC §6 modes in order with ``solve_stage`` deciding each stage.

    Parameters
    ----------
    problem : DeviationProblem
        The problem; its zones and mode define the stages.
    solver : str
        Registered name, stored in the result.
    solve_stage : callable
        ``solve_stage(stage) -> StageOutcome``.
    on_circle : bool
        True for the paper's problem: the returned point is projected onto the circle
        (``target = p(phi)`` with ``phi`` its angle, which removes the backend's feasibility
        tolerance on ``|p - c| = r``). False for the half-space QP variant, whose target may lie
        strictly inside the disk and is returned as found.
    extras : dict, optional
        Entries copied into the result's ``extras``.

    Returns
    -------
    DeviationResult
        ``status`` is the deciding stage's status, downgraded from ``optimal`` to ``feasible``
        when an earlier stage was skipped without an infeasibility proof. ``residual`` is the
        largest violation (m) of the deciding stage's constraints at the returned target;
        ``extras["stages"]`` lists every stage tried.
    """
    t0 = time.perf_counter()
    info: dict[str, Any] = dict(extras or {})
    log: list[dict[str, Any]] = []
    info["stages"] = log
    iters = 0
    backend_time = 0.0
    if not phi_blocked(problem, 0.0):
        target = problem.point(0.0)
        return DeviationResult("free", 0.0, target, None,
                               float(np.hypot(*(target - problem.goal))), None, solver,
                               "optimal", time.perf_counter() - t0, 0, 0.0, info)
    proven = True
    for stage in stages(problem):
        out = solve_stage(stage)
        iters += out.iterations or 0
        backend_time += out.backend_time
        log.append({"kind": stage.kind, "zone": stage.zone, "status": out.status,
                    "iterations": out.iterations, **out.extras})
        info["backend_time"] = backend_time
        if out.point is not None and out.status in ("optimal", "feasible", "time_limit",
                                                   "iteration_limit"):
            p = np.asarray(out.point, dtype=float)
            phi = _phi_of(problem, p)
            if on_circle:
                phi = _tie_break(problem, stage, phi)
            target = problem.point(phi) if on_circle else p
            status = out.status if (proven or out.status != "optimal") else "feasible"
            info.update(out.extras)
            return DeviationResult(stage.kind, phi, target, stage.zone,
                                   float(np.hypot(*(target - problem.goal))), None, solver,
                                   status, time.perf_counter() - t0, iters,
                                   stage_violation(problem, stage, target), info)
        if out.status == "infeasible":
            continue
        if out.status == "local_infeasible":
            proven = False
            continue
        # no answer and no proof: stop here (safe: the planner stops or slows down)
        info["message"] = f"{stage.kind} stage ended with status {out.status!r}"
        return DeviationResult("infeasible", None, None, None, None, None, solver, out.status,
                               time.perf_counter() - t0, iters, None, info)
    return DeviationResult("infeasible", None, None, None, None, None, solver,
                           "infeasible" if proven else "local_infeasible",
                           time.perf_counter() - t0, iters, None, info)


# -- a cheap, rigorous bound on the admissible angles (seeds local methods) -----------------
def _in_open(A: np.ndarray, b: np.ndarray, P: np.ndarray, tol: float) -> np.ndarray:
    """``(T,)``: points ``P`` lie in the open zone by more than ``tol``."""
    return np.max(A @ P.T - b[:, None], axis=0) < -tol


def _blocked_points(problem: DeviationProblem, k: int, P: np.ndarray, tol: float) -> np.ndarray:
    """``(T,)``: zone ``k`` blocks targets ``P`` by more than ``tol`` (module docstring tests)."""
    z = problem.zones[k]
    if problem.constraint == "endpoint":
        return _in_open(z.A, z.b, P, tol)
    c = problem.position
    S = z.A @ P.T - z.b[:, None]                                   # (E, T)
    edge = (np.minimum(S, (z.A @ c - z.b)[:, None]) >= -tol).any(axis=0)
    D = P - c
    n = np.maximum(np.hypot(D[:, 0], D[:, 1]), 1e-300)
    X = cross(D[:, None, :], (z.vertices - c)[None, :, :]) / n[:, None]   # (T, nv)
    side = (X.min(axis=1) >= -tol) | (X.max(axis=1) <= tol)
    return ~(edge | side)


def admissible_mask(problem: DeviationProblem, stage: Stage, phi: np.ndarray,
                    tol: float | None = None) -> np.ndarray:
    """``(T,)``: ``p(phi)`` satisfies the stage's constraints to ``tol`` (m)."""
    tol = problem.tolerance if tol is None else tol
    P = problem.point(np.asarray(phi, float).reshape(-1))
    ok = np.ones(P.shape[0], bool)
    for k in stage.others:
        ok &= ~_blocked_points(problem, k, P, tol)
    if stage.zone is not None:
        z = problem.zones[stage.zone]
        ok &= np.max(z.A @ P.T - z.b[:, None], axis=0) <= tol
    return ok


def _certainly_excluded(problem: DeviationProblem, stage: Stage, lo: np.ndarray,
                        hi: np.ndarray, tol: float) -> np.ndarray:
    """``(T,)``: no angle of the arc ``[lo, hi]`` (width < pi) is admissible in ``stage``.

    * endpoint mode: the arc lies in the triangle of its end points and the apex of their
      tangents, ``c + r / cos(w / 2) * u(mid)``; a convex zone holding all three blocks it all;
    * path mode: if one convex zone meets the open segments to both ends, at points ``x_1``,
      ``x_2``, then ``[x_1, x_2]`` lies in the zone and within ``r`` of ``c`` and crosses every
      ray in between, so it blocks the whole arc;
    * fallback: an edge of ``Z_m`` with all three triangle points strictly outside it keeps the
      whole arc out of ``Z_m``.
    """
    q1 = problem.point(lo)
    q2 = problem.point(hi)
    half = 0.5 * (hi - lo)
    a = problem.heading + 0.5 * (lo + hi)
    R = problem.radius / np.cos(half)
    apex = problem.position + np.stack([R * np.cos(a), R * np.sin(a)], axis=-1)
    out = np.zeros(lo.shape, bool)
    for k in stage.others:
        if problem.constraint == "endpoint":
            z = problem.zones[k]
            out |= (_in_open(z.A, z.b, q1, tol) & _in_open(z.A, z.b, q2, tol)
                    & _in_open(z.A, z.b, apex, tol))
        else:
            out |= _blocked_points(problem, k, q1, tol) & _blocked_points(problem, k, q2, tol)
    if stage.zone is not None:
        z = problem.zones[stage.zone]
        S = np.minimum(np.minimum(z.A @ q1.T, z.A @ q2.T), z.A @ apex.T) - z.b[:, None]
        out |= (S > tol).any(axis=0)
    return out


@dataclass
class AngularBound:
    """Runs of arcs that may hold admissible angles; everything else is proven excluded.

    ``runs`` are ``(lo, hi, phi0)`` with ``lo <= hi`` (unwrapped, may leave (-pi, pi]) and
    ``phi0`` the best admissible sample of the run (or its middle when none is admissible).
    ``runs == []`` proves the stage infeasible (up to ``tol``).
    """

    runs: list[tuple[float, float, float]]
    cells: int
    any_admissible: bool


def angular_bound(problem: DeviationProblem, stage: Stage, grid: int = 72, depth: int = 10,
                  tol: float | None = None) -> AngularBound:
    """Branch on the angle: keep arcs with an admissible sample, drop arcs proven excluded by
    :func:`_certainly_excluded`, bisect the others up to ``depth`` times, and merge what is
    kept into runs of adjacent arcs."""
    tol = problem.tolerance if tol is None else tol
    step = 2 * math.pi / grid
    lo = -math.pi + step * np.arange(grid)
    hi = lo + step
    keep_lo, keep_hi = [], []
    for level in range(depth + 1):
        if lo.size == 0:
            break
        mid = 0.5 * (lo + hi)
        ok = (admissible_mask(problem, stage, lo, tol) | admissible_mask(problem, stage, mid, tol)
              | admissible_mask(problem, stage, hi, tol))
        excl = ~ok & _certainly_excluded(problem, stage, lo, hi, tol)
        undecided = ~ok & ~excl
        keep_lo.append(lo[ok])
        keep_hi.append(hi[ok])
        if level == depth:
            keep_lo.append(lo[undecided])
            keep_hi.append(hi[undecided])
            break
        m = mid[undecided]
        lo, hi = np.concatenate([lo[undecided], m]), np.concatenate([m, hi[undecided]])
    klo = np.concatenate(keep_lo) if keep_lo else np.zeros(0)
    khi = np.concatenate(keep_hi) if keep_hi else np.zeros(0)
    if klo.size == 0:
        return AngularBound([], 0, False)
    order = np.argsort(klo)
    klo, khi = klo[order], khi[order]
    runs: list[list[float]] = []
    for a, b in zip(klo, khi, strict=True):
        if runs and a <= runs[-1][1] + 1e-15:
            runs[-1][1] = max(runs[-1][1], b)
        else:
            runs.append([a, b])
    if len(runs) > 1 and runs[0][0] <= -math.pi + 1e-15 and runs[-1][1] >= math.pi - 1e-15:
        last = runs.pop()                                    # merge across +-pi
        runs[0] = [last[0] - 2 * math.pi, runs[0][1]]
    out = []
    any_ok = False
    for a, b in runs:
        s = np.linspace(a, b, max(3, int(math.ceil((b - a) / step * 4)) + 1))
        ok = admissible_mask(problem, stage, s, tol)
        if ok.any():
            any_ok = True
            j = int(np.argmin(np.where(ok, problem.objective(s), np.inf)))
            out.append((float(a), float(b), float(s[j])))
        else:
            out.append((float(a), float(b), float(0.5 * (a + b))))
    return AngularBound(out, int(klo.size), any_ok)
