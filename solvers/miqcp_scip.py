r"""The deviation problem as a global mixed-integer program, solved by SCIP (``miqcp``).

Formulation (SPEC §6, eqs. 15-18), in the shifted variable ``u = p - c`` (m):

.. math::

    \min_{u, z} \; -(g - c)^T u \quad \text{s.t.} \quad u^T u = r^2,

which is ``|p - g|^2 = r^2 + |g - c|^2 - 2 (g - c)^T u`` up to constants, so the objective is
linear and the only non-convexity is the circle equality. Each zone ``k`` that must not block
the target becomes a disjunction with one binary per option and ``sum_i z_ki >= 1``:

* endpoint mode, one option per edge ``i``: ``A_ki u - b'_ki >= -M_ki (1 - z_ki)`` with
  ``b' = b - A c``;
* path mode (see :mod:`.programs`): an edge ``i`` with ``A_ki c >= b_ki`` and
  ``A_ki u - b'_ki >= -M_ki (1 - z_ki)``, or every vertex ``v_j`` left of the ray
  (``u x (v_j - c) >= -M_j (1 - z_L)``) or every vertex right of it
  (``u x (v_j - c) <= M_j (1 - z_R)``).

The big-M constants come from the geometry, not a guess: over the circle ``|u| = r`` and unit
``A_ki``, ``A_ki u >= -r``, so ``M_ki = max(0, b'_ki + r)`` is the smallest constant that makes
the constraint void when ``z_ki = 0``; likewise ``|u x (v - c)| <= r |v - c|`` gives
``M_j = r |v_j - c|``. A zone with an edge whose outer side holds the whole disk can never
block and adds nothing. The fallback zone ``Z_m`` adds ``A_m u <= b'_m``.

SCIP proves global optimality (``status == "optimal"``) or infeasibility of each stage; the
result's ``extras["gap"]`` is SCIP's relative optimality gap of the deciding stage and
``extras["nodes"]`` its branch-and-bound nodes. ``iterations`` counts LP iterations.
The point SCIP returns satisfies the circle to its feasibility tolerance; it is projected onto
the circle (its angle is kept) and ``residual`` reports the zone constraints' violation there.
Ties between optimal angles are not broken by SPEC §6's rule: the objective matches the exact
solver, the angle may be the mirror image when two optima tie.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass

import numpy as np
import pyscipopt

from comet_opt.core.problem import DeviationProblem, DeviationResult, ProblemError

from .programs import Stage, StageOutcome, run_stages, settings_of

__all__ = ["MiqcpSettings", "solve", "stage_model"]


@dataclass(frozen=True)
class MiqcpSettings:
    """SCIP settings.

    Attributes
    ----------
    time_limit : float
        Seconds for the whole solve (every stage, model building included): each stage's
        ``limits/time`` is what is left; a stage that runs out ends the solve with status
        ``time_limit`` (mode ``infeasible`` unless SCIP had found an admissible point).
    feastol : float
        SCIP's feasibility tolerance (``numerics/feastol``); the default ``1e-9`` keeps the
        returned point within nanometres of the zone boundaries.
    gap : float
        Relative gap at which SCIP stops (``limits/gap``); 0 = prove optimality.
    threads : int
        Kept at 1: SCIP's wheel runs single-threaded.
    """

    time_limit: float = 10.0
    feastol: float = 1e-9
    gap: float = 0.0
    threads: int = 1

    def __post_init__(self) -> None:
        for name in ("time_limit", "feastol", "gap"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ProblemError(f"{name}: expected a number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not (self.time_limit > 0 and math.isfinite(self.time_limit)):
            raise ProblemError("time_limit: must be a finite number > 0")
        if not (0 < self.feastol < 1e-3):
            raise ProblemError("feastol: must be in (0, 1e-3)")
        if not (0 <= self.gap < 1):
            raise ProblemError("gap: must be in [0, 1)")


def _add_zone(model, u, problem: DeviationProblem, k: int, name: str) -> bool:
    """Add "zone ``k`` does not block ``c + u``"; False when the zone can never block."""
    z = problem.zones[k]
    c = problem.position
    r = problem.radius
    bp = z.b - z.A @ c                                  # b' = b - A c
    if np.any(bp <= -r):                                # an outer side holds the whole disk
        return False
    options = []                                        # (binary, [(lhs_expr, sense, M)])
    if problem.constraint == "endpoint":
        edges = range(len(bp))
    else:
        edges = [i for i in range(len(bp)) if bp[i] <= 0.0]   # A_i c >= b_i
    for i in edges:
        zi = model.addVar(vtype="B", name=f"{name}_e{i}")
        M = max(0.0, float(bp[i]) + r)
        model.addCons(z.A[i, 0] * u[0] + z.A[i, 1] * u[1] - float(bp[i]) >= -M * (1 - zi))
        options.append(zi)
    if problem.constraint == "path":
        rel = z.vertices - c
        zl = model.addVar(vtype="B", name=f"{name}_left")
        zr = model.addVar(vtype="B", name=f"{name}_right")
        for j, w in enumerate(rel):
            M = r * float(np.hypot(*w))
            # u x w = u_x w_y - u_y w_x
            model.addCons(float(w[1]) * u[0] - float(w[0]) * u[1] >= -M * (1 - zl),
                          name=f"{name}_l{j}")
            model.addCons(float(w[1]) * u[0] - float(w[0]) * u[1] <= M * (1 - zr),
                          name=f"{name}_r{j}")
        options += [zl, zr]
    model.addCons(pyscipopt.quicksum(options) >= 1, name=f"{name}_any")
    return True


def stage_model(problem: DeviationProblem, stage: Stage, settings: MiqcpSettings,
                time_limit: float | None = None):
    """The SCIP model of one stage; returns ``(model, (u_x, u_y))``.

    ``time_limit`` (s; default ``settings.time_limit``) is SCIP's ``limits/time``.
    """
    r = problem.radius
    c = problem.position
    model = pyscipopt.Model("deviation")
    model.hideOutput()
    model.setParam("limits/time", settings.time_limit if time_limit is None else time_limit)
    model.setParam("numerics/feastol", settings.feastol)
    model.setParam("limits/gap", settings.gap)
    u = (model.addVar("u_x", lb=-r, ub=r), model.addVar("u_y", lb=-r, ub=r))
    model.addCons(u[0] * u[0] + u[1] * u[1] == r * r, name="circle")
    for k in stage.others:
        _add_zone(model, u, problem, k, f"z{k}")
    if stage.zone is not None:
        zm = problem.zones[stage.zone]
        bp = zm.b - zm.A @ c
        for i in range(len(bp)):
            model.addCons(zm.A[i, 0] * u[0] + zm.A[i, 1] * u[1] <= float(bp[i]),
                          name=f"in{stage.zone}_{i}")
    d = problem.goal - c
    model.setObjective(-float(d[0]) * u[0] - float(d[1]) * u[1], "minimize")
    return model, u


_STATUS = {"optimal": "optimal", "infeasible": "infeasible", "timelimit": "time_limit",
           "gaplimit": "feasible", "nodelimit": "iteration_limit",
           "totalnodelimit": "iteration_limit", "stallnodelimit": "iteration_limit",
           "sollimit": "feasible", "bestsollimit": "feasible", "memlimit": "error",
           "userinterrupt": "error", "inforunbd": "infeasible", "unbounded": "error"}


def _solve_stage(problem: DeviationProblem, stage: Stage, settings: MiqcpSettings,
                 deadline: float) -> StageOutcome:
    t0 = time.perf_counter()
    left = deadline - t0
    if left <= 0.0:
        return StageOutcome("time_limit", None, 0, 0.0,
                            {"message": f"time limit of {settings.time_limit:g} s reached "
                                        "before this stage"})
    try:
        model, u = stage_model(problem, stage, settings, left)
        model.optimize()
        raw = model.getStatus()
        status = _STATUS.get(raw, "error")
        iters = int(model.getNLPIterations())
        extras = {"scip_status": raw, "nodes": int(model.getNNodes())}
        point = None
        if model.getNSols() > 0 and status != "infeasible":
            sol = model.getBestSol()
            point = problem.position + np.array([model.getSolVal(sol, u[0]),
                                                 model.getSolVal(sol, u[1])])
            extras["gap"] = float(model.getGap())
        elif status in ("optimal", "feasible"):
            status = "error"                              # claimed a solution but has none
    except Exception as exc:  # noqa: BLE001 - backend errors become a status (SPEC)
        return StageOutcome("error", None, None, time.perf_counter() - t0,
                            {"message": f"SCIP: {exc}"})
    return StageOutcome(status, point, iters, time.perf_counter() - t0, extras)


def solve(problem: DeviationProblem, **settings) -> DeviationResult:
    """Solve ``problem`` to proven global optimality with SCIP (see module docstring).

    Keyword arguments are :class:`MiqcpSettings` fields.
    """
    s = settings_of(MiqcpSettings, settings, "miqcp")
    deadline = time.perf_counter() + s.time_limit
    return run_stages(problem, "miqcp", lambda st: _solve_stage(problem, st, s, deadline),
                      extras={"formulation": "miqcp", "time_limit": s.time_limit})


