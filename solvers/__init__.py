"""Deviation solvers and the MPC behind one small interface (in the style of qpsolvers).

Every deviation solver is a function ``solve(problem, **settings) -> DeviationResult``
registered under a name. ``available_solvers`` lists those whose backend imports here;
:func:`solve_deviation` dispatches by name and raises :class:`SolverNotFound` naming the
installed ones and the pip extra that adds a missing one.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from .problem import (
    CometOptError,
    DeviationProblem,
    DeviationResult,
    ProblemError,
    SolverError,
    SolverNotFound,
    Zone,
    wrap_angle,
)

__all__ = [
    "CometOptError", "DeviationProblem", "DeviationResult", "ProblemError", "SolverError",
    "SolverNotFound", "Zone", "wrap_angle", "available_solvers", "solve_deviation",
    "register_solver", "SOLVER_EXTRAS",
]

#: name -> (module, function, pip extra that provides the backend)
_REGISTRY: dict[str, tuple[str, str, str | None]] = {
    "exact": ("comet_opt.solvers.exact", "solve", None),
}
#: Solver modules that register more names when imported (each guards its own imports).
_PLUGIN_MODULES: tuple[str, ...] = (
    "comet_opt.solvers.miqcp_scip",
    "comet_opt.solvers.nlp_casadi",
    "comet_opt.solvers.halfspace_qp",
    "comet_opt.solvers.qp_osqp_",
)
SOLVER_EXTRAS: dict[str, str | None] = {
    "miqcp": "global",
    "nlp-ipopt": None, "nlp-fatrop": None, "nlp-sqp": None,
    "qp-daqp": "qp", "qp-quadprog": "qp", "qp-osqp": None, "qp-clarabel": "qp",
    "qp-piqp": "qp", "qp-proxqp": "qp", "qp-highs": "qp", "qp-osqp-direct": None,
}
_loaded: dict[str, Callable[..., DeviationResult]] = {}


def register_solver(name: str, module: str, function: str = "solve",
                    extra: str | None = None) -> None:
    """Register a deviation solver ``module.function`` under ``name``."""
    _REGISTRY[name] = (module, function, extra)


def _load(name: str) -> Callable[..., DeviationResult] | None:
    if name in _loaded:
        return _loaded[name]
    module, function, _ = _REGISTRY[name]
    try:
        fn = getattr(importlib.import_module(module), function)
    except ImportError:
        return None
    _loaded[name] = fn
    return fn


def _plugins() -> None:
    for mod in _PLUGIN_MODULES:
        try:
            importlib.import_module(mod)
        except ImportError:
            pass


def available_solvers() -> list[str]:
    """Names of the registered solvers whose backend is installed."""
    _plugins()
    return [name for name in _REGISTRY if _load(name) is not None]


def solve_deviation(problem: DeviationProblem, solver: str = "exact",
                    **settings) -> DeviationResult:
    """Solve ``problem`` with the named solver."""
    _plugins()
    if solver not in _REGISTRY:
        raise SolverNotFound(
            f"solver {solver!r} is not registered; available: {', '.join(available_solvers())}")
    fn = _load(solver)
    if fn is None:
        extra = _REGISTRY[solver][2]
        hint = f" (pip install 'comet-opt[{extra}]')" if extra else ""
        raise SolverNotFound(f"solver {solver!r} is not installed{hint}; available: "
                             f"{', '.join(available_solvers())}")
    return fn(problem, **settings)
