"""Settings profiles (``default``, ``high_accuracy``, ``low_accuracy``), as in qpbenchmark.

A profile fixes two things:

* the **success tolerances** used to judge every answer (the same for all solvers, so the
  success rates are comparable): ``objective_tol`` (m) on ``|p(phi) - g|`` against the exact
  optimum, ``feasibility_tol`` (m) for the admissibility check of
  :func:`comet_opt.solvers.exact.verify`, ``control_tol`` on the MPC's first control against
  a converged reference (m/s^2 and rad/s^2 on the accelerations, or the commanded speeds:
  whatever the controller's first control is);
* the **solver settings** passed to each solver family (``exact`` takes none; the programs and
  the MPC backends take their own tolerances). ``default`` passes nothing: each solver runs
  with its own defaults, which is what a user gets out of the box.

Which family a registered solver belongs to is decided by :func:`family_of` from its name.
A setting a solver does not take is not passed: :func:`settings_for` filters by the solver
function's signature when the function is known, and the report lists what was passed.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Profile", "PROFILES", "family_of", "settings_for", "get_profile",
           "WARM_START_KEYWORD"]


@dataclass(frozen=True)
class Profile:
    """One tolerance profile.

    Attributes
    ----------
    name : str
    objective_tol : float
        Allowed ``|objective - exact objective|`` (m) for a deviation answer to count.
    feasibility_tol : float
        Geometric tolerance (m) of the admissibility/optimality check (``verify``).
    control_tol : float
        Allowed infinity-norm distance of the MPC's first control from the reference.
    time_limit : float
        Seconds; a failed run counts as this time in the shifted geometric mean (qpbenchmark).
    settings : dict
        Solver family -> keyword settings.
    """

    name: str
    objective_tol: float
    feasibility_tol: float
    control_tol: float
    time_limit: float
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for f in ("objective_tol", "feasibility_tol", "control_tol", "time_limit"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"profile {self.name}: {f} must be a finite number > 0")


def _accuracy(level: str) -> dict[str, dict[str, Any]]:
    """Solver settings for one accuracy level, per family, under the names the solvers take.

    * ``global`` (:class:`~comet_opt.solvers.miqcp_scip.MiqcpSettings`): SCIP's relative gap,
      feasibility tolerance and time limit per stage;
    * ``nlp`` (:class:`~comet_opt.solvers.nlp_casadi.NlpSettings`): admissibility tolerance
      of a returned point (m) and the iteration limit of each local solve;
    * ``qp`` (:class:`~comet_opt.solvers.halfspace_qp.HalfspaceQpSettings`): admissibility
      tolerance (m); the backends keep their tightened options (``BACKEND_OPTIONS``);
    * ``mpc`` (:class:`~comet_opt.solvers.mpc.MPCSettings`): NLP tolerance and osqp
      ``eps_abs = eps_rel``.
    """
    if level == "high":
        return {"global": {"gap": 0.0, "feastol": 1e-10, "time_limit": 10.0},
                "nlp": {"tol": 1e-9, "max_iter": 500},
                "qp": {"tol": 1e-9},
                "mpc": {"tol": 1e-10, "qp_eps": 1e-9, "max_iter": 500}}
    return {"global": {"gap": 1e-3, "feastol": 1e-6, "time_limit": 1.0},
            "nlp": {"tol": 1e-4, "max_iter": 50},
            "qp": {"tol": 1e-4},
            "mpc": {"tol": 1e-4, "qp_eps": 1e-3, "max_iter": 30}}


#: Keyword under which each family takes a warm start (besides names in the signature).
WARM_START_KEYWORD: dict[str, str] = {"nlp": "warm_start"}


PROFILES: dict[str, Profile] = {
    "default": Profile("default", objective_tol=1e-5, feasibility_tol=1e-5, control_tol=1e-3,
                       time_limit=1.0, settings={}),
    "high_accuracy": Profile("high_accuracy", objective_tol=1e-8, feasibility_tol=1e-8,
                             control_tol=1e-6, time_limit=1.0,
                             settings=_accuracy("high")),
    "low_accuracy": Profile("low_accuracy", objective_tol=1e-3, feasibility_tol=1e-3,
                            control_tol=1e-2, time_limit=1.0,
                            settings=_accuracy("low")),
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ValueError(f"profile: unknown {name!r}; known: {', '.join(PROFILES)}")
    return PROFILES[name]


def family_of(solver: str) -> str:
    """The settings family of a registered deviation solver or an MPC backend name.

    The family each solver *declares* in the registry (:func:`comet_opt.solvers.solver_family`:
    ``exact``, ``batched``, ``global``, ``nlp``, ``qp``, ``other``), never guessed from the
    name; ``mpc:*`` names are MPC backends (``mpc``); an unregistered name is ``other`` (run
    with no settings).
    """
    if solver.startswith("mpc:"):
        return "mpc"
    from comet_opt.core.errors import SolverNotFound
    from comet_opt.solvers import solver_family

    try:
        return solver_family(solver)
    except SolverNotFound:
        return "other"


def settings_for(profile: Profile, solver: str,
                 function: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Settings of ``profile`` for ``solver``, filtered by ``function``'s signature if given."""
    wanted = dict(profile.settings.get(family_of(solver), {}))
    if function is None or not wanted:
        return wanted
    try:
        params = inspect.signature(function).parameters
    except (TypeError, ValueError):
        return wanted
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return wanted
    return {k: v for k, v in wanted.items() if k in params}
