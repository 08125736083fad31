"""Deviation solvers and the MPC behind one small interface (in the style of qpsolvers).

Every deviation solver is a function ``solve(problem, **settings) -> DeviationResult``
registered under a name with its *kind*: ``exact`` (the closed-form reference), ``program``
(a constrained program solved by a real solver; ``qp-*`` are the documented half-space
variant), or ``batched`` (the exact algorithm vectorised). The table below names every
built-in solver without importing it; :func:`available_solvers` lists those whose backend is
installed (found by ``importlib.util.find_spec``, so listing is cheap), :func:`solve_deviation`
dispatches by name and raises :class:`SolverNotFound` naming the installed ones and the pip extra
that adds a missing one. The MPC lives in :mod:`comet_opt.solvers.mpc`.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
from collections.abc import Callable
from typing import Any, NamedTuple

from comet_opt.core.errors import UsageError
from comet_opt.core.problem import (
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
    "SolverNotFound", "Zone", "wrap_angle", "SolverInfo", "available_solvers", "solver_info",
    "registered_solvers", "solver_family",
    "solver_function", "solve_deviation", "register_solver", "unregister_solver",
    "SOLVER_EXTRAS", "KINDS", "FAMILIES", "SolverWorker", "solve_isolated",
]

KINDS = ("exact", "program", "batched")
#: Settings families (what a benchmark tolerance profile configures, SPEC-independent):
#: declared per solver, never guessed from its name.
FAMILIES = ("exact", "batched", "global", "nlp", "qp", "other")
#: qpsolvers backends whose Python package is a core dependency of comet-opt (no extra).
_CORE_QP = ("osqp",)


class SolverInfo(NamedTuple):
    """A registered deviation solver."""

    module: str
    function: str = "solve"
    extra: str | None = None          # pip extra of comet-opt that installs the backend
    kind: str = "program"             # one of KINDS
    requires: tuple[str, ...] = ()    # importable modules the backend needs
    description: str = ""
    family: str = "other"             # one of FAMILIES
    settings: tuple[tuple[str, Any], ...] = ()   # fixed keyword arguments of the function
    native: bool = True               # runs native code: commands run it in a worker process
    time_limit: bool = False          # accepts a ``time_limit`` setting (s, the whole solve)


_QP = "half-space QP variant (target in the disk; qpsolvers backend {})"
_STATIC: dict[str, SolverInfo] = {
    "exact": SolverInfo("comet_opt.solvers.exact", "solve", None, "exact", (),
                        "closed form (SPEC §6)", "exact", native=False),
    "batched": SolverInfo("comet_opt.solvers.batched", "solve", None, "batched", (),
                          "closed form, numpy-vectorised over problems", "batched",
                          native=False),
    "torch-batched": SolverInfo("comet_opt.solvers.batched_torch", "solve", "torch", "batched",
                                ("torch",), "closed form, torch-vectorised (GPU if present)",
                                "batched"),
    "miqcp": SolverInfo("comet_opt.solvers.miqcp_scip", "solve", "global", "program",
                        ("pyscipopt",), "global MIQCP (SCIP)", "global", time_limit=True),
    **{f"nlp-{b}": SolverInfo("comet_opt.solvers.nlp_casadi", f"solve_{b}", None, "program",
                              ("casadi",), f"dual separating-hyperplane NLP (casadi {b})",
                              "nlp", time_limit=True)
       for b in ("ipopt", "fatrop", "sqp")},
    "qp-osqp-direct": SolverInfo("comet_opt.solvers.qp_osqp_direct", "solve_osqp_direct", None,
                                 "program", ("osqp",),
                                 "half-space QP variant (osqp set up once, then updated)", "qp"),
}
_USER: dict[str, SolverInfo] = {}
_REMOVED: set[str] = set()
_loaded: dict[str, Callable[..., DeviationResult]] = {}


@functools.cache
def _qp_table() -> dict[str, SolverInfo]:
    """One ``qp-<backend>`` per solver that ``qpsolvers`` can drive here
    (``qpsolvers.available_solvers``, read once: importing qpsolvers takes ~0.7 s, so the
    table is built the first time a ``qp-*`` name or the whole list is asked for). A backend
    that qpsolvers drives needs no code change here."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a core dependency
        return {}
    return {f"qp-{b}": SolverInfo("comet_opt.solvers.halfspace_qp", "solve",
                                  None if b in _CORE_QP else "qp", "program", ("qpsolvers",),
                                  _QP.format(b), "qp", (("backend", b),))
            for b in sorted(qpsolvers.available_solvers)}


def _table(with_qp: bool = True) -> dict[str, SolverInfo]:
    table = dict(_STATIC)
    if with_qp:
        table.update(_qp_table())
    table.update(_USER)
    for name in _REMOVED:
        table.pop(name, None)
    return table


def register_solver(name: str, module: str, function: str = "solve", extra: str | None = None,
                    kind: str = "program", requires: tuple[str, ...] = (),
                    description: str = "", family: str = "other", native: bool = True,
                    time_limit: bool = False) -> None:
    """Register a deviation solver ``module.function`` under ``name``.

    ``native`` (default True: unknown code is treated as unsafe) makes the commands run it in
    a worker process (:mod:`comet_opt.solvers.isolation`); ``time_limit`` says that it takes
    a ``time_limit`` setting (s) bounding the whole solve.
    """
    for field_name, value in (("name", name), ("module", module), ("function", function)):
        if not isinstance(value, str) or not value:
            raise UsageError(f"{field_name}: expected a non-empty string, got {value!r}")
    if kind not in KINDS:
        raise UsageError(f"kind: must be one of {KINDS}, got {kind!r}")
    if family not in FAMILIES:
        raise UsageError(f"family: must be one of {FAMILIES}, got {family!r}")
    _USER[name] = SolverInfo(module, function, extra, kind, tuple(requires), description,
                             family, (), bool(native), bool(time_limit))
    _REMOVED.discard(name)
    _loaded.pop(name, None)


def unregister_solver(name: str) -> None:
    """Remove a solver registered with :func:`register_solver` (no error if absent)."""
    if _USER.pop(name, None) is None:
        _REMOVED.add(name)
    _loaded.pop(name, None)


def solver_info(name: str) -> SolverInfo:
    """The registry entry of ``name`` (raises :class:`SolverNotFound`)."""
    if not isinstance(name, str):
        raise SolverNotFound(f"solver: expected a name, got {type(name).__name__}; available: "
                             f"{', '.join(available_solvers())}")
    table = _table(with_qp=name.startswith("qp-"))
    try:
        return table[name]
    except KeyError:
        hint = (" (qpsolvers cannot drive that backend here; pip install 'comet-opt[qp]' "
                "for more)") if name.startswith("qp-") else ""
        raise SolverNotFound(f"solver {name!r} is not registered{hint}; available: "
                             f"{', '.join(available_solvers())}") from None


def solver_family(name: str) -> str:
    """The declared settings family of a registered solver (:data:`FAMILIES`)."""
    return solver_info(name).family


def _installed(info: SolverInfo) -> bool:
    try:
        return all(importlib.util.find_spec(m) is not None for m in info.requires)
    except (ImportError, ValueError):
        return False


def registered_solvers() -> dict[str, SolverInfo]:
    """A copy of the registry: name -> :class:`SolverInfo`, installed or not."""
    return _table()


def available_solvers(kind: str | None = None) -> list[str]:
    """Names of the registered solvers whose backend is installed (optionally of one kind)."""
    return [n for n, info in _table().items()
            if (kind is None or info.kind == kind) and _installed(info)]


def __getattr__(name: str):
    if name == "SOLVER_EXTRAS":     # solver name -> the pip extra of its backend (None: core)
        return {n: i.extra for n, i in _table().items()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def solver_function(name: str) -> Callable[..., DeviationResult]:
    """The callable behind ``name`` (imports its module on first use)."""
    info = solver_info(name)
    if name in _loaded:
        return _loaded[name]
    try:
        fn = getattr(importlib.import_module(info.module), info.function)
    except ImportError as exc:
        hint = f" (pip install 'comet-opt[{info.extra}]')" if info.extra else ""
        raise SolverNotFound(f"solver {name!r} is not installed{hint}: {exc}; available: "
                             f"{', '.join(available_solvers())}") from None
    if info.settings:
        fn = functools.partial(fn, **dict(info.settings))
    _loaded[name] = fn
    return fn


def solve_deviation(problem: DeviationProblem, solver: str = "exact",
                    **settings) -> DeviationResult:
    """Solve ``problem`` with the named solver, in this process.

    :func:`comet_opt.solvers.isolation.solve_isolated` runs native solvers behind a crash
    boundary with a time limit instead (what the commands do).
    """
    if not isinstance(problem, DeviationProblem):
        raise ProblemError(f"problem: expected a DeviationProblem, got {type(problem).__name__}")
    fn = solver_function(solver)
    if settings:
        _check_settings(solver, fn, settings)
    return fn(problem, **settings)


def _check_settings(name: str, fn: Callable[..., DeviationResult], settings: dict) -> None:
    """Unknown settings of a solver without ``**settings`` are a :class:`ProblemError`."""
    import inspect

    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return                                   # the solver checks its own settings
    known = [k for k, p in params.items() if p.kind is not inspect.Parameter.POSITIONAL_ONLY][1:]
    for key in settings:
        if key not in known:
            raise ProblemError(f"{key}: not a setting of solver {name!r} (settings: "
                               f"{', '.join(known) or 'none'})")


from .isolation import SolverWorker, solve_isolated  # noqa: E402 - needs the registry above
