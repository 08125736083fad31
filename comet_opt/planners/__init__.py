"""Local planners for the simulator: one interface, ``step(observation) -> Command``.

Built in: ``dwa`` (the baseline), ``dwa-frozone`` and ``dwa-comet`` (DWA steered by Frozone's
or CoMet's deviation angle, the paper's Table III) and ``mpc-comet`` (the unicycle MPC of
:mod:`comet_opt.solvers.mpc` with CoMet's zones). Add your own with :func:`register_planner`.
"""

from .base import Command, KnownGroup, Observation, Planner, PlannerContext, RobotLimits
from .registry import (
    BUILTIN_PLANNERS,
    available_planners,
    make_planner,
    planner_factory,
    register_planner,
)

__all__ = ["Command", "KnownGroup", "Observation", "Planner", "PlannerContext", "RobotLimits",
           "BUILTIN_PLANNERS", "available_planners", "make_planner", "planner_factory",
           "register_planner"]
