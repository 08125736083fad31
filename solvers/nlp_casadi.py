r"""The deviation problem as a smooth program in the dual, separating-hyperplane form (``nlp-*``).

Variables: the deviation ``phi`` and, per zone ``k`` that must not block, multipliers
``lambda_k >= 0`` (one per edge). With ``p(phi) = c + R(phi) v_rob t_h`` (SPEC §6):

.. math::

    \min_{\phi, \lambda} |p(\phi) - g|^2 \quad \text{s.t.} \quad
    (A_k p(\phi) - b_k)^T \lambda_k \ge d, \quad \lambda_k \ge 0, \quad N(\lambda_k).

This is the separating-hyperplane form of optimisation-based collision avoidance: the line
``w^T z = b_k^T lambda_k`` with ``w = A_k^T lambda_k`` has the zone on one side and the target on
the other. Two normalisations ``N``:

* ``margin = 0`` (default, SPEC §6's closed zones): ``1^T lambda_k = 1``. Then
  ``max_lambda (A_k p - b_k)^T lambda_k = max_i (A_ki p - b_ki)``, so the constraint holds iff
  ``p`` is not in the open zone. (The textbook normalisation ``|A_k^T lambda_k| <= 1`` is void
  for ``d = 0``: ``lambda_k = 0`` satisfies it.)
* ``margin = d > 0``: ``|A_k^T lambda_k|^2 <= 1``, the OBCA form; the constraint holds iff the
  Euclidean distance from ``p`` to the zone is at least ``d``.

In path mode the same ``lambda_k`` must also hold at the robot, ``(A_k c - b_k)^T lambda_k >= d``:
the linear function ``(A_k z - b_k)^T lambda_k`` is then at least ``d`` along the whole segment
``[c, p]``, and by Farkas' lemma every separating line of the segment and the zone has this form.
The fallback zone ``Z_m`` adds ``A_m p(phi) <= b_m`` (eq. 18).

The program is non-convex (the circle, the bilinear products). It is solved locally from
several starts seeded by a cheap, rigorous bound (:func:`.programs.angular_bound`): ``grid``
arcs of the circle, each kept when a sample on it satisfies the stage's own constraints,
dropped when a convexity argument proves the whole arc excluded, bisected otherwise (up to
``depth`` times). Every run of kept arcs is one start, from its best admissible sample, with
``phi`` bounded to the run; a ``warm_start`` angle inside a run adds one more start, tried
first. The best admissible local optimum is kept. When the bound keeps nothing, the stage is
proven infeasible (status ``infeasible``); otherwise a local method proves nothing: found
answers have status ``feasible``, and a stage in which no start reached an admissible point
is ``local_infeasible``.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError, wrap_angle

from .programs import (
    Stage,
    StageOutcome,
    angular_bound,
    run_stages,
    settings_of,
    stage_violation,
)

__all__ = ["NlpSettings", "solve", "solve_ipopt", "solve_fatrop", "solve_sqp", "stage_nlp"]

METHODS = ("ipopt", "fatrop", "sqp")


def _integer(value) -> bool:
    """An integer setting (Python or numpy, not bool)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


@dataclass(frozen=True)
class NlpSettings:
    """Settings of the smooth program.

    Attributes
    ----------
    method : {"ipopt", "fatrop", "sqp"}
        casadi ``nlpsol`` plugin (``sqp`` = ``sqpmethod`` with the ``qrqp`` QP solver).
    margin : float
        ``d`` (m); 0 reproduces SPEC §6 (boundary points are admissible).
    grid : int
        Arcs of the cheap bound that seeds the starts (:func:`.programs.angular_bound`).
    depth : int
        Bisections of the bound's undecided arcs.
    tol : float
        Admissibility tolerance (m) on a returned point's constraint violation (interior-point
        methods stop ~1e-7 m inside the constraints' tolerance band; fatrop does here).
    max_iter : int
        Iteration limit of each local solve.
    warm_start : float or None
        A deviation to start from first (for example the previous control step's).
    time_limit : float
        Seconds for the whole solve. Checked before each stage and each local solve; ipopt
        also gets it as ``max_wall_time`` and ipopt and sqpmethod an iteration callback that
        stops them at the deadline. fatrop has no way to stop a running solve: the commands
        run these solvers in a worker process that is killed past the limit
        (:mod:`comet_opt.solvers.isolation`). A stage that runs out ends the solve with status
        ``time_limit`` (with the best admissible point found so far, if any).
    """

    method: str = "ipopt"
    margin: float = 0.0
    grid: int = 72
    depth: int = 10
    tol: float = 1e-6
    max_iter: int = 200
    warm_start: float | None = None
    time_limit: float = 10.0

    def __post_init__(self) -> None:
        for name in ("margin", "tol", "time_limit"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ProblemError(f"{name}: expected a number, got {value!r}")
        if not (self.time_limit > 0 and math.isfinite(self.time_limit)):
            raise ProblemError("time_limit: must be a finite number > 0")
        if self.method not in METHODS:
            raise ProblemError(f"method: must be one of {', '.join(METHODS)}")
        if not (self.margin >= 0 and math.isfinite(self.margin)):
            raise ProblemError("margin: must be a finite number >= 0")
        if not (_integer(self.grid) and 8 <= self.grid <= 100_000):
            raise ProblemError("grid: must be an integer in [8, 100000]")
        if not (_integer(self.depth) and 0 <= self.depth <= 30):
            raise ProblemError("depth: must be an integer in [0, 30]")
        if not (self.tol > 0):
            raise ProblemError("tol: must be > 0")
        if not (_integer(self.max_iter) and 1 <= self.max_iter <= 1_000_000):
            raise ProblemError("max_iter: must be an integer in [1, 1000000]")
        for name in ("grid", "depth", "max_iter"):
            object.__setattr__(self, name, int(getattr(self, name)))
        w = self.warm_start
        if w is not None and (isinstance(w, bool) or not isinstance(w, numbers.Real)
                              or not math.isfinite(w)):
            raise ProblemError("warm_start: must be a finite angle or None")


def _blocking_zones(problem: DeviationProblem, stage: Stage) -> list[int]:
    """Zones of the stage that can block at all (no edge's outer side holds the disk)."""
    r = problem.radius
    out = []
    for k in stage.others:
        z = problem.zones[k]
        if not np.any(z.b - z.A @ problem.position <= -r):
            out.append(k)
    return out


class _Deadline(ca.Callback):
    """casadi iteration callback that asks the solver to stop once ``deadline`` has passed."""

    def __init__(self, nx: int, ng: int, deadline: float) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.deadline = nx, ng, deadline
        self.construct("deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        return [1 if time.perf_counter() > self.deadline else 0]


class _Solver:
    """An ``nlpsol`` Function with the callback it needs kept alive (casadi does not)."""

    def __init__(self, fn, callback) -> None:
        self.fn, self.callback = fn, callback

    def __call__(self, **kwargs):
        return self.fn(**kwargs)

    def stats(self) -> dict:
        return self.fn.stats()


def _nlpsol(method: str, nlp: dict, max_iter: int, deadline: float | None = None):
    nx, ng = nlp["x"].numel(), nlp["g"].numel()
    cb = None if deadline is None or method == "fatrop" else _Deadline(nx, ng, deadline)
    extra = {} if cb is None else {"iteration_callback": cb}
    if method == "ipopt":
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.max_iter": max_iter, "ipopt.tol": 1e-10,
                "ipopt.constr_viol_tol": 1e-10, **extra}
        if deadline is not None:
            opts["ipopt.max_wall_time"] = max(1e-3, deadline - time.perf_counter())
        return _Solver(ca.nlpsol("deviation", "ipopt", nlp, opts), cb)
    if method == "fatrop":
        opts = {"print_time": False, "structure_detection": "none",
                "fatrop.print_level": 0, "fatrop.max_iter": max_iter, "fatrop.tol": 1e-10}
        return _Solver(ca.nlpsol("deviation", "fatrop", nlp, opts), None)
    opts = {"print_time": False, "print_header": False, "print_iteration": False,
            "print_status": False, "qpsol": "qrqp", "max_iter": max_iter,
            "convexify_strategy": "eigen-clip", "tol_pr": 1e-10, "tol_du": 1e-10,
            "error_on_fail": False,
            "qpsol_options": {"print_iter": False, "print_header": False,
                              "error_on_fail": False}, **extra}
    return _Solver(ca.nlpsol("deviation", "sqpmethod", nlp, opts), cb)


def stage_nlp(problem: DeviationProblem, stage: Stage, settings: NlpSettings,
              deadline: float | None = None):
    """Build one stage's NLP; returns ``(solver, lbg, ubg, zones, sizes)``.

    ``deadline`` (a ``time.perf_counter()`` value) stops ipopt and sqpmethod when it passes.
    """
    c = problem.position
    r = problem.radius
    h = problem.heading
    zones = _blocking_zones(problem, stage)
    sizes = [problem.zones[k].A.shape[0] for k in zones]
    phi = ca.SX.sym("phi")
    lam = ca.SX.sym("lam", sum(sizes))
    p = ca.vertcat(c[0] + r * ca.cos(h + phi), c[1] + r * ca.sin(h + phi))
    g_expr, lbg, ubg = [], [], []
    d = settings.margin
    off = 0
    for k, n in zip(zones, sizes, strict=True):
        z = problem.zones[k]
        lk = lam[off:off + n]
        off += n
        A = ca.DM(z.A)
        b = ca.DM(z.b)
        g_expr.append(ca.dot(ca.mtimes(A, p) - b, lk))          # (A p - b)^T lambda >= d
        lbg.append(d)
        ubg.append(math.inf)
        if problem.constraint == "path":
            g_expr.append(ca.dot(ca.DM(z.A @ c - z.b), lk))     # (A c - b)^T lambda >= d
            lbg.append(d)
            ubg.append(math.inf)
        if d == 0.0:
            g_expr.append(ca.sum1(lk))                          # simplex: 1^T lambda = 1
            lbg.append(1.0)
            ubg.append(1.0)
        else:
            w = ca.mtimes(A.T, lk)
            g_expr.append(ca.dot(w, w))                         # |A^T lambda|^2 <= 1
            lbg.append(-math.inf)
            ubg.append(1.0)
    if stage.zone is not None:
        zm = problem.zones[stage.zone]
        g_expr.append(ca.mtimes(ca.DM(zm.A), p) - ca.DM(zm.b))  # A_m p <= b_m (eq. 18)
        lbg += [-math.inf] * zm.A.shape[0]
        ubg += [0.0] * zm.A.shape[0]
    f = ca.sumsqr(p - ca.DM(problem.goal))
    x = ca.vertcat(phi, lam)
    nlp = {"x": x, "f": f, "g": ca.vertcat(*g_expr) if g_expr else ca.SX(0, 1)}
    return _nlpsol(settings.method, nlp, settings.max_iter, deadline), lbg, ubg, zones, sizes


def _starts(problem: DeviationProblem, stage: Stage, settings: NlpSettings):
    """``(phi0, lo, hi)`` triples from the cheap bound, and whether it proved infeasibility."""
    bound = angular_bound(problem, stage, settings.grid, settings.depth)
    out = [(phi0, lo, hi) for lo, hi, phi0 in bound.runs]
    if settings.warm_start is not None and out:
        w = float(settings.warm_start)
        for _phi0, lo, hi in out:
            wu = lo + ((w - lo) % (2 * math.pi))
            if wu <= hi:
                out.insert(0, (wu, lo, hi))
                break
    return out, not bound.runs


def _lambda0(problem: DeviationProblem, zones, sizes, phi0: float, margin: float):
    p = problem.point(phi0)
    lam = []
    for k, n in zip(zones, sizes, strict=True):
        z = problem.zones[k]
        s = z.A @ p - z.b
        if problem.constraint == "path":
            s = np.minimum(s, z.A @ problem.position - z.b)
        e = np.zeros(n)
        e[int(np.argmax(s))] = 1.0
        lam.append(e)
    return np.concatenate(lam) if lam else np.zeros(0)


def _solve_stage(problem: DeviationProblem, stage: Stage, s: NlpSettings,
                 deadline: float) -> StageOutcome:
    t0 = time.perf_counter()
    out_of_time = {"message": f"time limit of {s.time_limit:g} s reached", "method": s.method}
    if t0 >= deadline:
        return StageOutcome("time_limit", None, 0, 0.0, out_of_time)
    try:
        solver, lbg, ubg, zones, sizes = stage_nlp(problem, stage, s, deadline)
    except Exception as exc:  # noqa: BLE001 - backend errors become a status
        return StageOutcome("error", None, None, time.perf_counter() - t0,
                            {"message": f"casadi: {exc}"})
    nl = sum(sizes)
    best = None
    iters = 0
    returns: dict[str, int] = {}
    starts, proven = _starts(problem, stage, s)
    if proven:
        return StageOutcome("infeasible", None, 0, time.perf_counter() - t0,
                            {"starts": 0, "proof": "angular bound", "method": s.method})
    timed_out = False
    for phi0, lo, hi in starts:
        if time.perf_counter() >= deadline:
            timed_out = True
            break
        x0 = np.concatenate([[phi0], _lambda0(problem, zones, sizes, phi0, s.margin)])
        lbx = np.concatenate([[lo], np.zeros(nl)])
        ubx = np.concatenate([[hi], np.full(nl, math.inf)])
        try:
            sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = solver.stats()
        except Exception as exc:  # noqa: BLE001
            returns["exception"] = returns.get("exception", 0) + 1
            last_msg = str(exc)
            continue
        ret = str(stats.get("return_status", stats.get("success")))
        returns[ret] = returns.get(ret, 0) + 1
        iters += int(stats.get("iter_count", 0) or 0)
        phi = wrap_angle(float(sol["x"][0]))
        viol = stage_violation(problem, stage, problem.point(phi))
        if s.margin > 0:
            viol = max(viol, _margin_violation(problem, zones, phi, s.margin))
        if viol > s.tol:
            continue
        obj = float(problem.objective(phi))
        if best is None or obj < best[1] - 1e-12:
            best = (phi, obj)
    extras = {"starts": len(starts), "returns": returns, "method": s.method}
    if "exception" in returns:
        extras["message"] = last_msg
    dt = time.perf_counter() - t0
    timed_out = timed_out or time.perf_counter() >= deadline
    if timed_out:
        extras.update(out_of_time)
    if best is None:
        return StageOutcome("time_limit" if timed_out else "local_infeasible", None, iters, dt,
                            extras)
    return StageOutcome("time_limit" if timed_out else "feasible", problem.point(best[0]),
                        iters, dt, extras)


def _margin_violation(problem: DeviationProblem, zones, phi: float, d: float) -> float:
    """How much closer than ``d`` the target (or segment) comes to a zone (m)."""
    import shapely

    p = problem.point(phi)
    geom = (shapely.Point(p) if problem.constraint == "endpoint"
            else shapely.LineString([problem.position, p]))
    return max([0.0] + [d - problem.zones[k].shape.distance(geom) for k in zones])


def solve(problem: DeviationProblem, **settings) -> DeviationResult:
    """Solve ``problem`` with the smooth dual program (see module docstring).

    Keyword arguments are :class:`NlpSettings` fields.
    """
    s = settings_of(NlpSettings, settings, "nlp")
    deadline = time.perf_counter() + s.time_limit
    return run_stages(problem, f"nlp-{s.method}",
                      lambda st: _solve_stage(problem, st, s, deadline),
                      extras={"formulation": "nlp", "margin": s.margin,
                              "time_limit": s.time_limit})


def solve_ipopt(problem: DeviationProblem, **settings) -> DeviationResult:
    """:func:`solve` with ipopt (interior point)."""
    return solve(problem, **{**settings, "method": "ipopt"})


def solve_fatrop(problem: DeviationProblem, **settings) -> DeviationResult:
    """:func:`solve` with fatrop (structure detection off: one stage)."""
    return solve(problem, **{**settings, "method": "fatrop"})


def solve_sqp(problem: DeviationProblem, **settings) -> DeviationResult:
    """:func:`solve` with casadi's sqpmethod and the qrqp QP solver."""
    return solve(problem, **{**settings, "method": "sqp"})


