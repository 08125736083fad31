"""Benchmark metrics: correctness of an answer, time statistics, performance profiles.

Success (qpbenchmark's "found and correct", with this project's ground truth): a deviation
answer counts only when

1. its mode equals the exact solver's (``free``, ``avoid``, ``fallback`` or ``infeasible``),
   and for ``fallback`` the zone too;
2. its objective ``|p(phi) - g|`` is within ``objective_tol`` of the exact optimum
   (the *optimality gap* ``objective - objective*``);
3. it is admissible according to the independent checker
   :func:`comet_opt.solvers.exact.verify` at ``feasibility_tol`` (its shapely checks of the
   returned point or segment: ``*_admissible`` and ``fallback_inside``, as
   :func:`comet_opt.bench.agreement.compare` uses them).

Optimality is judged by the gap to the exact optimum, and the exact reference itself is checked
with every test of ``verify`` at the strict default tolerance (1e-6 m; ``ref_verified``). The
optimality and "no solution exists" tests of ``verify`` are not applied to the solver's answer
at the profile's tolerance: ``verify`` shrinks the zones by ``tol`` for them, so at
``low_accuracy`` (1 mm) a zone 1-10 mm wide vanishes and correct ``fallback`` and
``infeasible`` answers would be refuted.

The *primal residual* is measured here, not taken from the solver: the distance of the
returned target from the reachable circle ``|p - c| = r`` plus the depth of the target inside
any zone it must avoid (endpoint mode; in path mode the deepest point of the segment), or its
distance outside the fallback zone.

Times: median, 90th percentile and the shifted geometric mean
``SGM = exp(mean(log(t_i + s))) - s`` with the shift ``s = 10 us`` (qpbenchmark's 10 s shift
suits QPs that take seconds, not deviation problems that take microseconds); a failed run
counts as the profile's time limit, as in qpbenchmark.

Dolan-More performance profile: for problem ``p`` and solver ``s`` the ratio
``r_ps = t_ps / min_s t_ps`` (``inf`` on failure); ``rho_s(tau)`` is the fraction of problems
with ``r_ps <= tau``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comet_opt.core.problem import DeviationProblem, DeviationResult

__all__ = ["DeviationCheck", "check_deviation", "admissible_by_verify", "primal_residual",
           "shifted_geometric_mean", "time_stats", "performance_profile", "SHIFT"]

#: Shift of the shifted geometric mean (s).
SHIFT = 10e-6


@dataclass(frozen=True)
class DeviationCheck:
    success: bool
    gap: float            # objective - exact objective (m), nan when not comparable
    residual: float       # primal residual (m), nan when there is no point
    reason: str           # "" on success, else why it failed


def _depth(A: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """How deep ``p`` lies inside ``{A z <= b}`` (> 0 inside, <= 0 outside)."""
    return float(np.min(b - A @ p))


def _segment_depth(A: np.ndarray, b: np.ndarray, c: np.ndarray, p: np.ndarray,
                   samples: int = 33) -> float:
    s = np.linspace(0.0, 1.0, samples)[:, None]
    pts = c + s * (p - c)
    return float(np.max(np.min(b[None, :] - pts @ A.T, axis=1)))


def primal_residual(problem: DeviationProblem, result: DeviationResult) -> float:
    """Constraint violation of ``result``'s target in metres (see the module docstring)."""
    if result.phi is None and result.target is None:
        return math.nan
    p = (np.asarray(result.target, float) if result.target is not None
         else problem.point(float(result.phi)))
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        return math.inf
    viol = abs(float(np.hypot(*(p - problem.position))) - problem.radius)
    for k, z in enumerate(problem.zones):
        if not z.has_interior:
            continue
        if result.mode == "fallback" and k == result.zone:
            viol = max(viol, -_depth(z.A, z.b, p))
            continue
        if problem.constraint == "endpoint":
            d = _depth(z.A, z.b, p)
        else:
            d = _segment_depth(z.A, z.b, problem.position, p)
        viol = max(viol, d)
    return max(viol, 0.0)


def check_deviation(problem: DeviationProblem, reference: DeviationResult,
                    result: DeviationResult, objective_tol: float, feasibility_tol: float,
                    verified: bool | None = None) -> DeviationCheck:
    """Judge ``result`` against the exact ``reference`` (see the module docstring).

    ``verified`` may pass a cached outcome of the admissibility check for this answer.
    """
    residual = primal_residual(problem, result)
    if result.mode != reference.mode:
        return DeviationCheck(False, math.nan, residual,
                              f"mode {result.mode} != exact {reference.mode}")
    if reference.mode == "infeasible":
        return DeviationCheck(True, 0.0, residual, "")
    if result.phi is None or not math.isfinite(float(result.phi)):
        return DeviationCheck(False, math.nan, residual, "no angle returned")
    if reference.mode == "fallback" and result.zone != reference.zone:
        return DeviationCheck(False, math.nan, residual,
                              f"fallback zone {result.zone} != exact {reference.zone}")
    obj = float(problem.objective(float(result.phi)))
    gap = obj - float(reference.objective)
    if abs(gap) > objective_tol:
        return DeviationCheck(False, gap, residual, f"optimality gap {gap:.3g} m")
    if verified is None:
        verified = admissible_by_verify(problem, result, feasibility_tol)
    if not verified:
        return DeviationCheck(False, gap, residual, "rejected by verify")
    return DeviationCheck(True, gap, residual, "")


def admissible_by_verify(problem: DeviationProblem, result: DeviationResult,
                         tol: float) -> bool:
    """The admissibility checks of :func:`~comet_opt.solvers.exact.verify` at ``tol``."""
    from comet_opt.solvers.exact import verify

    v = verify(problem, result, tol=tol)
    return all(ok for name, ok in v.checks.items() if "admissible" in name or "inside" in name)


def shifted_geometric_mean(times: Sequence[float], shift: float = SHIFT) -> float:
    """``exp(mean(log(t + shift))) - shift``; nan for no times."""
    t = np.asarray(times, float)
    if t.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def time_stats(times: Sequence[float], success: Sequence[bool], time_limit: float,
               shift: float = SHIFT) -> dict[str, float]:
    """Median and p90 of the measured times, and the SGM with failures at ``time_limit``."""
    t = np.asarray(times, float)
    ok = np.asarray(success, bool)
    if t.size == 0:
        return {"median": math.nan, "p90": math.nan, "sgm": math.nan}
    penal = np.where(ok & np.isfinite(t), t, time_limit)
    return {"median": float(np.median(t[np.isfinite(t)])) if np.isfinite(t).any() else math.nan,
            "p90": float(np.percentile(t[np.isfinite(t)], 90)) if np.isfinite(t).any()
            else math.nan,
            "sgm": shifted_geometric_mean(penal, shift)}


def performance_profile(times: np.ndarray, success: np.ndarray,
                        taus: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Dolan-More profile of ``times`` (problems x solvers) with ``success`` masks.

    Returns ``(taus, rho)`` with ``rho[:, s]`` the fraction of problems that solver ``s``
    solved within ``tau`` times the best solver's time on that problem. Problems no solver
    solved count against every solver.
    """
    t = np.where(success, np.asarray(times, float), np.inf)
    best = np.min(t, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(best), t / best, np.inf)
    if taus is None:
        finite = ratio[np.isfinite(ratio)]
        hi = max(2.0, float(finite.max()) * 1.05) if finite.size else 2.0
        taus = np.geomspace(1.0, hi, 200)
    rho = np.stack([(ratio <= tau).mean(axis=0) for tau in taus])
    return taus, rho
