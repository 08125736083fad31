r"""Half-space QPs: the convex subproblems of a chosen side per zone (``qp-<backend>``).

**This is a documented variant, not the paper's problem.** The paper's target lies on the
circle ``|p - c| = r`` (the robot keeps its speed and turns, SPEC §6). Here the target may lie
anywhere in the *disk* ``|p - c| <= r``: a target strictly inside the disk means the robot
slows down (to ``|p - c| / t_h``) instead of turning further. For one choice ``sigma`` of a
separating option per zone the subproblem is a QP in ``u = p - c``:

.. math::

    \min_u |u - (g - c)|^2 \quad \text{s.t.} \quad n_j^T u \le \rho \;(j = 1..N), \quad
    G_{k, \sigma_k} u \le h_{k, \sigma_k} \;\forall k, \quad A_m u \le b_m - A_m c,

where the disk is the regular ``N``-gon ``n_j^T u <= rho`` with ``n_j`` at angles
``heading + 2 pi j / N``: ``disk="outer"`` circumscribes the circle (``rho = r``, a relaxation:
every point of the circle is feasible, targets may exceed ``r`` by ``r (1 / cos(pi / N) - 1)``,
reported as ``extras["disk_excess"]``), ``disk="inner"`` is inscribed (``rho = r cos(pi / N)``,
never faster than ``r / t_h``). Options per zone (see :mod:`.programs`): an edge ``i``
(``A_i u >= b_i - A_i c``; in path mode only edges with the robot on their outer side), and in
path mode the wedges "all vertices left" / "all vertices right" of the ray to ``u``, linear
in ``u``.

Selection of the options (recorded in ``extras["selection"]`` as ``{zone: option}``):

* ``"exhaustive"``: every combination (up to ``max_combinations``), the best kept;
* ``"branch"``: disjunctive branch-and-bound: solve without a zone's options, branch on the
  zone that blocks the QP's point worst, prune by the QP bound; complete, usually few QPs;
* ``"goal"``: a heuristic, one QP: per zone the option with most slack at the goal's
  direction on the circle; no proof (status ``feasible`` / ``local_infeasible``);
* ``"auto"`` (default): exhaustive when the combinations are at most ``max_combinations``,
  else branch.

The complete selections give the variant's optimum (``status == "optimal"`` for the variant)
and prove a stage infeasible when every QP is infeasible. With ``disk="outer"`` the variant
relaxes the paper's problem stage by stage, so its objective never exceeds the exact one in the
same mode and zone; the cross-check (:mod:`comet_opt.bench.agreement`) compares it that way.
``extras["interior"]`` is True when the target lies strictly inside the circle (slowing down),
``extras["speed_scale"] = |p - c| / r``. Modes keep SPEC §6's order and names: ``free`` (the
current trajectory enters no zone), ``avoid`` (a target in the disk outside every zone),
``fallback``, ``infeasible``.

Backends are every solver ``qpsolvers`` can drive here (``qp-<name>`` for each name in
``qpsolvers.available_solvers``: daqp, quadprog, osqp, clarabel, piqp, proxqp, highs with the
``[qp]`` extra; a solver qpsolvers adds needs no change here), with tightened tolerances where
the defaults are too loose (:data:`BACKEND_OPTIONS`: the first-order and interior-point
solvers are 1e-3-1e-5 off on these problems, ProxQP needs ``check_duality_gap``), and osqp
driven directly (``qp-osqp-direct``, :mod:`.qp_osqp_direct`), set up once per stage and
updated per QP.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import qpsolvers

from comet_opt.core.errors import SolverNotFound
from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError

from .programs import Stage, StageOutcome, run_stages, settings_of, zone_violation

__all__ = ["BACKEND_OPTIONS", "qpsolvers_backend", "HalfspaceQpSettings", "ZoneOption", "StageQp",
           "QpAnswer", "QpsolversBackend", "solve", "stage_qp", "solve_stage", "polygon_feasible",
           "unconstrained_feasible"]

#: Accuracy settings per backend (NOTES.md: osqp's default eps 1e-3 and ProxQP without the
#: duality-gap check return wrong answers on small 2-D QPs).
BACKEND_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},
    "quadprog": {},
    "highs": {},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 20000},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "check_duality_gap": True,
               "eps_duality_gap_abs": 1e-10, "eps_duality_gap_rel": 0.0, "max_iter": 10000},
}

SELECTIONS = ("auto", "exhaustive", "branch", "goal")


@dataclass(frozen=True)
class HalfspaceQpSettings:
    """Settings of the half-space QP variant.

    Attributes
    ----------
    backend : str
        A qpsolvers backend name (or ``"osqp-direct"`` with that module's factory).
    disk : {"outer", "inner"}
        Circumscribed (relaxation) or inscribed polygon for ``|u| <= r``.
    disk_sides : int
        ``N``, sides of the disk polygon.
    selection : {"auto", "exhaustive", "branch", "goal"}
        How the separating options are chosen (module docstring).
    max_combinations : int
        Largest enumeration for ``exhaustive`` / ``auto``.
    max_qps : int
        QPs per stage before ``branch`` stops with ``iteration_limit``.
    tol : float
        Admissibility tolerance (m) on a QP point (zone constraints and the QP's rows).
    confirm_infeasible : bool
        Re-check every infeasibility claim of the backend exactly (:func:`polygon_feasible`);
        a refuted claim counts as a backend failure. ProxQP makes such claims on ~5 % of
        these QPs even with tight tolerances.
    options : dict
        Extra backend options, overriding :data:`BACKEND_OPTIONS`.
    """

    backend: str = "daqp"
    disk: str = "outer"
    disk_sides: int = 64
    selection: str = "auto"
    max_combinations: int = 64
    max_qps: int = 5000
    tol: float = 1e-7
    confirm_infeasible: bool = True
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.disk not in ("outer", "inner"):
            raise ProblemError("disk: must be 'outer' or 'inner'")
        if not (isinstance(self.disk_sides, int) and self.disk_sides >= 8):
            raise ProblemError("disk_sides: must be an integer >= 8")
        if self.selection not in SELECTIONS:
            raise ProblemError(f"selection: must be one of {', '.join(SELECTIONS)}")
        if not (isinstance(self.max_combinations, int) and self.max_combinations >= 1):
            raise ProblemError("max_combinations: must be an integer >= 1")
        if not (isinstance(self.max_qps, int) and self.max_qps >= 1):
            raise ProblemError("max_qps: must be an integer >= 1")
        if not (self.tol > 0):
            raise ProblemError("tol: must be > 0")


@dataclass(frozen=True)
class ZoneOption:
    """One separating option of a zone: rows ``G u <= h`` and a label (``edge 2``, ``left``)."""

    label: str
    G: np.ndarray
    h: np.ndarray


@dataclass(frozen=True)
class StageQp:
    """The QP data of one stage: fixed rows (disk, fallback zone) and options per zone."""

    P: np.ndarray
    q: np.ndarray
    G0: np.ndarray
    h0: np.ndarray
    zones: tuple[int, ...]
    options: tuple[tuple[ZoneOption, ...], ...]
    rho: float

    def rows(self, choice: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """``G, h`` for a (partial) choice ``{position in zones: option index}``."""
        G = [self.G0]
        h = [self.h0]
        for pos, j in sorted(choice.items()):
            o = self.options[pos][j]
            G.append(o.G)
            h.append(o.h)
        return np.concatenate(G), np.concatenate(h)


def _unit_rows(G: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(G, axis=1)
    n = np.where(n > 0, n, 1.0)
    return G / n[:, None], h / n


def stage_qp(problem: DeviationProblem, stage: Stage, settings: HalfspaceQpSettings) -> StageQp:
    """Build the QP data of ``stage`` (shifted variable ``u = p - c``)."""
    c = problem.position
    r = problem.radius
    N = settings.disk_sides
    ang = problem.heading + 2 * math.pi * np.arange(N) / N
    Gd = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    rho = r if settings.disk == "outer" else r * math.cos(math.pi / N)
    R_out = rho / math.cos(math.pi / N)                 # farthest polygon point from c
    G0, h0 = [Gd], [np.full(N, rho)]
    if stage.zone is not None:
        zm = problem.zones[stage.zone]
        G0.append(zm.A)
        h0.append(zm.b - zm.A @ c)
    zones, options = [], []
    for k in stage.others:
        z = problem.zones[k]
        bp = z.b - z.A @ c
        if np.any(bp <= -R_out):                        # an outer side holds the whole disk
            continue
        opts = []
        for i in range(len(bp)):
            if bp[i] > R_out:                           # the edge's outer side misses the disk
                continue
            if problem.constraint == "path" and bp[i] > 0.0:
                continue                                # the robot is not on its outer side
            opts.append(ZoneOption(f"edge {i}", -z.A[i:i + 1], -bp[i:i + 1]))
        if problem.constraint == "path":
            W = z.vertices - c
            rows = np.stack([W[:, 1], -W[:, 0]], axis=1)       # u x w = rows @ u
            Gl, hl = _unit_rows(-rows, np.zeros(len(W)))       # u x w >= 0: all left
            Gr, hr = _unit_rows(rows, np.zeros(len(W)))        # u x w <= 0: all right
            opts += [ZoneOption("left", Gl, hl), ZoneOption("right", Gr, hr)]
        zones.append(k)
        options.append(tuple(opts))
    P = 2.0 * np.eye(2)
    q = -2.0 * (problem.goal - c)
    return StageQp(P, q, np.concatenate(G0), np.concatenate(h0), tuple(zones), tuple(options),
                   rho)


@dataclass
class QpAnswer:
    """One QP's outcome: ``status`` is ``solved``, ``infeasible`` or ``failed``."""

    status: str
    x: np.ndarray | None = None
    iterations: int | None = None
    time: float = 0.0
    message: str = ""


class QpBackend(Protocol):
    """Solves the QPs of one stage; ``choice`` selects option rows of :class:`StageQp`."""

    def __call__(self, choice: dict[int, int], x0: np.ndarray | None) -> QpAnswer: ...


def _iterations(extras: dict[str, Any]) -> int | None:
    info = extras.get("info")
    for obj, key in ((info, "iter"), (info, "iterations")):
        v = getattr(obj, key, None)
        if v is not None:
            try:
                return int(v)
            except (TypeError, ValueError):
                pass
    if "iterations" in extras:
        return int(np.asarray(extras["iterations"]).ravel()[0])
    return None


class QpsolversBackend:
    """A :class:`QpBackend` through ``qpsolvers.solve_problem`` (dense matrices, new per QP)."""

    #: KKT tolerance (primal, dual residuals and duality gap) for accepting a solution,
    #: relative to ``max(1, |q|_inf)`` (the gap is in m^2 and grows with the goal distance).
    kkt_tol = 1e-6

    def __init__(self, qp: StageQp, name: str, options: dict[str, Any]):
        self.qp = qp
        self.name = name
        self.options = {**BACKEND_OPTIONS.get(name, {}), **options}

    def __call__(self, choice: dict[int, int], x0: np.ndarray | None) -> QpAnswer:
        G, h = self.qp.rows(choice)
        options = self.options
        if self.name == "osqp" and options.get("polish") and \
                unconstrained_feasible(self.qp, G, h):
            # osqp's polish prints "Polishing not needed" on stdout when no row is active
            options = {**options, "polish": False}
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(qpsolvers.Problem(self.qp.P, self.qp.q, G, h),
                                              solver=self.name, initvals=x0, **options)
        except Exception as exc:  # noqa: BLE001 - backend errors become a status
            return QpAnswer("failed", None, None, time.perf_counter() - t0, str(exc))
        dt = time.perf_counter() - t0
        it = _iterations(sol.extras)
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return QpAnswer("infeasible", None, it, dt)
        try:
            eps = self.kkt_tol * max(1.0, float(np.abs(self.qp.q).max()))
            optimal = bool(sol.is_optimal(eps))
        except Exception:  # noqa: BLE001 - no duals: fall back on the caller's row check
            optimal = True
        if not optimal:
            # ProxQP returns found=True with a point that is not optimal (even with status
            # PRIMAL_INFEASIBLE); never pass such a point on as a solution
            return QpAnswer("failed", None, it, dt,
                            f"{self.name}: found=True but the KKT conditions fail")
        return QpAnswer("solved", np.asarray(sol.x, float), it, dt)


def unconstrained_feasible(qp: StageQp, G: np.ndarray, h: np.ndarray) -> bool:
    """True when the unconstrained minimiser ``u = -P^-1 q`` satisfies ``G u <= h``."""
    u = -np.linalg.solve(qp.P, qp.q)
    return bool(np.all(G @ u <= h))


def polygon_feasible(G: np.ndarray, h: np.ndarray, n_disk: int, tol: float) -> bool:
    """Exact test that ``{u : G u <= h + tol}`` is non-empty, for a QP of :func:`stage_qp`.

    The first ``n_disk`` rows are the disk polygon (a bounded regular polygon); the others clip
    it one by one (Sutherland-Hodgman against a half-plane keeps a convex polygon convex).
    Used to confirm a backend's infeasibility claim independently of the backend.
    """
    a = np.arctan2(G[:n_disk, 1], G[:n_disk, 0])
    order = np.argsort(a)
    Gd, hd = G[:n_disk][order], h[:n_disk][order]
    nxt = np.roll(np.arange(n_disk), -1)
    M = np.stack([Gd, Gd[nxt]], axis=1)                   # vertex j: rows j and j+1 tight
    V = np.linalg.solve(M, np.stack([hd, hd[nxt]], axis=1)[..., None])[..., 0]
    for g, b in zip(G[n_disk:], h[n_disk:] + tol, strict=True):
        if V.shape[0] == 0:
            return False
        s = V @ g - b
        inside = s <= 0.0
        if inside.all():
            continue
        if not inside.any():
            return False
        out = []
        n = V.shape[0]
        for j in range(n):
            k = (j + 1) % n
            if inside[j]:
                out.append(V[j])
            if inside[j] != inside[k]:
                t = s[j] / (s[j] - s[k])
                out.append(V[j] + t * (V[k] - V[j]))
        V = np.asarray(out)
    return V.shape[0] > 0


def _score(problem: DeviationProblem, option: ZoneOption, u: np.ndarray) -> float:
    """Slack of an option at ``u`` (larger = more comfortably satisfied)."""
    return float(np.min(option.h - option.G @ u))


class _StageRun:
    """The QPs of one stage: each solve counted and its answer checked independently of the
    backend (rows at the returned point, infeasibility claims by polygon clipping)."""

    def __init__(self, problem: DeviationProblem, qp: StageQp, settings: HalfspaceQpSettings,
                 solve_qp: QpBackend) -> None:
        self.problem, self.qp, self.settings, self.solve_qp = problem, qp, settings, solve_qp
        self.count = {"qps": 0, "iterations": 0, "failed": 0, "backend_time": 0.0}
        self.messages: list[str] = []

    def run(self, choice: dict[int, int], x0: np.ndarray | None = None) -> QpAnswer:
        qp, tol = self.qp, self.settings.tol
        try:
            ans = self.solve_qp(choice, x0)
        except Exception as exc:  # noqa: BLE001 - a backend error is a failed QP
            ans = QpAnswer("failed", message=f"{type(exc).__name__}: {exc}")
        self.count["qps"] += 1
        self.count["iterations"] += ans.iterations or 0
        self.count["backend_time"] += ans.time
        if ans.status == "solved":
            G, h = qp.rows(choice)
            if float(np.max(G @ ans.x - h)) > tol * max(1.0, self.problem.scale):
                ans = QpAnswer("failed", None, ans.iterations, ans.time,
                               "point violates the QP's rows")
        elif (ans.status == "infeasible" and self.settings.confirm_infeasible
              and polygon_feasible(*qp.rows(choice), self.settings.disk_sides, tol)):
            ans = QpAnswer("failed", None, ans.iterations, ans.time,
                           "infeasibility claim refuted by polygon clipping")
        if ans.status == "failed":
            self.count["failed"] += 1
            if ans.message and len(self.messages) < 3:
                self.messages.append(ans.message)
        return ans

    def value(self, u: np.ndarray) -> float:
        """The objective ``|u - (g - c)|^2``."""
        return float(np.sum((u - (self.problem.goal - self.problem.position)) ** 2))

    def worst_zone(self, u: np.ndarray, choice: dict[int, int]) -> int | None:
        """The unchosen zone (position in ``qp.zones``) that ``u`` violates most, if any."""
        worst, pos_w = self.settings.tol, None
        for pos, k in enumerate(self.qp.zones):
            if pos in choice:
                continue
            v = zone_violation(self.problem, k, self.problem.position + u)
            if v > worst:
                worst, pos_w = v, pos
        return pos_w

    # -- selections (module docstring); each returns (best, complete, hit the QP limit) ------
    def exhaustive(self):
        best = None                                    # (value, u, choice)
        for combo in itertools.product(*[range(len(o)) for o in self.qp.options]):
            choice = dict(enumerate(combo))
            ans = self.run(choice)
            if ans.status == "solved" and (best is None or self.value(ans.x) < best[0] - 1e-15):
                best = (self.value(ans.x), ans.x, choice)
        return best, True, False

    def goal(self):
        problem = self.problem
        d = problem.goal - problem.position
        nd = float(np.hypot(*d))
        u0 = d / nd * problem.radius if nd > 0 else np.zeros(2)
        choice = {pos: int(np.argmax([_score(problem, o, u0) for o in opts]))
                  for pos, opts in enumerate(self.qp.options)}
        ans = self.run(choice)
        best = (self.value(ans.x), ans.x, choice) if ans.status == "solved" else None
        return best, False, False

    def branch(self):
        """Disjunctive branch-and-bound: the QP bounds its whole subtree."""
        best = None
        stack: list[tuple[dict[int, int], np.ndarray | None]] = [({}, None)]
        while stack:
            if self.count["qps"] >= self.settings.max_qps:
                return best, True, True
            choice, x0 = stack.pop()
            ans = self.run(choice, x0)
            if ans.status != "solved":
                continue
            val = self.value(ans.x)
            if best is not None and val >= best[0] - 1e-12:
                continue
            pos = self.worst_zone(ans.x, choice)
            if pos is None:
                best = (val, ans.x, choice)
                continue
            order = sorted(range(len(self.qp.options[pos])),
                           key=lambda j, p=pos, x=ans.x: _score(self.problem,
                                                                self.qp.options[p][j], x))
            for j in order:                        # most promising option popped first
                stack.append(({**choice, pos: j}, ans.x))
        return best, True, False

    def outcome(self, best, complete: bool, limit: bool, selection: str, n_comb: int,
                t0: float) -> StageOutcome:
        """The stage's :class:`StageOutcome` from the best point found (if any)."""
        problem, qp, tol, count = self.problem, self.qp, self.settings.tol, self.count
        extras: dict[str, Any] = {"selection_method": selection, "combinations": n_comb,
                                  "qp_solves": count["qps"], "qp_failures": count["failed"]}
        if self.messages:
            extras["message"] = "; ".join(self.messages)
        dt = time.perf_counter() - t0
        if best is not None:
            u = best[1]
            nu = float(np.hypot(*u))
            extras.update({
                "selection": {int(qp.zones[pos]): qp.options[pos][j].label
                              for pos, j in sorted(best[2].items())},
                "interior": bool(nu < problem.radius * (1 - 1e-9) - tol),
                "speed_scale": nu / problem.radius,
                "disk_excess": max(0.0, nu - problem.radius),
            })
            status = "optimal" if complete and not count["failed"] and not limit else "feasible"
            if limit:
                status = "iteration_limit"
            return StageOutcome(status, problem.position + u, count["iterations"],
                                count["backend_time"], extras)
        if limit:
            return StageOutcome("iteration_limit", None, count["iterations"], dt, extras)
        if count["failed"]:
            return StageOutcome("numerical_error", None, count["iterations"], dt, extras)
        return StageOutcome("infeasible" if complete else "local_infeasible", None,
                            count["iterations"], count["backend_time"], extras)


def solve_stage(problem: DeviationProblem, stage: Stage, settings: HalfspaceQpSettings,
                backend: Callable[[StageQp], QpBackend]) -> StageOutcome:
    """Solve one stage of the variant with the selection of ``settings``.

    A combination's point must also clear the zones without a chosen option (``branch``
    checks that itself; ``exhaustive`` and ``goal`` choose one option for every zone).
    """
    t0 = time.perf_counter()
    qp = stage_qp(problem, stage, settings)
    run = _StageRun(problem, qp, settings, backend(qp))
    n_comb = math.prod(len(o) for o in qp.options)
    selection = settings.selection
    if selection == "auto":
        selection = "exhaustive" if n_comb <= settings.max_combinations else "branch"
    if selection == "exhaustive" and n_comb > settings.max_combinations:
        selection = "branch"
    if any(len(o) == 0 for o in qp.options):      # some zone cannot be avoided in the disk
        best, complete, limit = None, True, False
    else:
        best, complete, limit = getattr(run, selection)()
    return run.outcome(best, complete, limit, selection, n_comb, t0)


def qpsolvers_backend(settings: HalfspaceQpSettings) -> Callable[[StageQp], QpBackend]:
    """The factory of :class:`QpsolversBackend` for ``settings.backend`` (one level of
    dispatch: qpsolvers' own ``solve_problem(..., solver=name)``)."""
    if settings.backend not in qpsolvers.available_solvers:
        raise SolverNotFound(f"qpsolvers backend {settings.backend!r} is not installed; "
                             f"available: {', '.join(qpsolvers.available_solvers)}")
    return lambda qp: QpsolversBackend(qp, settings.backend, settings.options)


def solve(problem: DeviationProblem, *,
          backend_factory: Callable[[HalfspaceQpSettings], Callable[[StageQp], QpBackend]]
          | None = None, **settings) -> DeviationResult:
    """Solve the half-space QP variant of ``problem`` (see the module docstring).

    Keyword arguments are :class:`HalfspaceQpSettings` fields; ``backend_factory`` builds the
    per-stage QP backend from the settings (default :func:`qpsolvers_backend`; the direct osqp
    backend of :mod:`.qp_osqp_direct` passes its own).
    """
    s = settings_of(HalfspaceQpSettings, settings, "qp")
    factory = (qpsolvers_backend if backend_factory is None else backend_factory)(s)
    return run_stages(problem, f"qp-{s.backend}",
                      lambda st: solve_stage(problem, st, s, factory), on_circle=False,
                      extras={"formulation": "halfspace-qp", "variant": True,
                              "disk": s.disk, "disk_sides": s.disk_sides, "interior": False,
                              "speed_scale": 1.0})
