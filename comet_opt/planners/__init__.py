"""Local planners: one interface, ``step(observation) -> Command``; one module per method.

Built in (CrowdNav's ``policy/`` style): ``dwa`` (:mod:`.dwa`, the baseline),
``dwa-frozone`` (:mod:`.frozone_dwa`) and ``dwa-comet`` (:mod:`.comet_dwa`): DWA steered by
Frozone's or CoMet's deviation through the shared layer of :mod:`.steering` (the paper's
Table III), ``mpc-comet`` (:mod:`.mpc_comet`: the unicycle MPC of :mod:`comet_opt.solvers.mpc`
with CoMet's zones), and ``ttc`` (:mod:`.ttc`: a time-to-collision target sampler, the base
planner that does not collide) with the same two layers as ``ttc-frozone`` (:mod:`.ttc_frozone`)
and ``ttc-comet`` (:mod:`.ttc_comet`). Both base planners measure progress with the navigation
function of :mod:`.navigation`. Add your own with :func:`register_planner`.
"""

from comet_opt.core.planning import Command, KnownGroup, Observation, Planner

from .base import BasePlanner, PlannerContext, PlannerOptions
from .registry import (
    BUILTIN_PLANNERS,
    available_planners,
    make_planner,
    planner_class,
    planner_factory,
    planner_options,
    register_planner,
)

__all__ = ["Command", "KnownGroup", "Observation", "Planner", "PlannerContext",
           "PlannerOptions", "BasePlanner", "BUILTIN_PLANNERS", "available_planners",
           "make_planner", "planner_class", "planner_factory", "planner_options",
           "register_planner"]


def __getattr__(name: str):
    if name == "RobotLimits":
        from . import base

        return base.__getattr__(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
