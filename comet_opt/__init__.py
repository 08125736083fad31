"""comet-opt: cohesion-aware robot navigation in dense crowds (the CoMet method).

The data flow is one-way (SPEC): observations -> people (:mod:`comet_opt.types`) -> groups
(:mod:`comet_opt.groups`) -> cohesion (:mod:`comet_opt.cohesion`) -> freezing zones
(:mod:`comet_opt.freezing_zone`) -> deviation (:mod:`comet_opt.solvers`) -> local planner
(:mod:`comet_opt.planners`) -> command.
"""

from .params import CometParams, ParamsError
from .types import Face, Group, Person, RobotState

__version__ = "0.1.0"
__all__ = ["CometParams", "ParamsError", "Face", "Group", "Person", "RobotState", "__version__"]
