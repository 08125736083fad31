"""comet-opt: cohesion-aware robot navigation in dense crowds (the CoMet method).

The data flow is one-way (SPEC; ``docs/architecture.md``): observations -> people
(:mod:`comet_opt.core`) -> groups, cohesion, freezing zones and the deviation problems, built
by one scene pipeline (:mod:`comet_opt.method`) -> deviation (:mod:`comet_opt.solvers`) ->
local planner (:mod:`comet_opt.planners`) -> command.
"""

from . import _compat
from .core import (
    CometOptError,
    CometParams,
    Face,
    Group,
    ParamsError,
    Person,
    RobotState,
)

_compat.install()

__version__ = "0.2.0"
__all__ = ["CometOptError", "CometParams", "ParamsError", "Face", "Group", "Person",
           "RobotState", "__version__"]
