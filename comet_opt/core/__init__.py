"""The bottom layer: domain types, parameters, the deviation problem and the one error root.

Everything above (solvers, models, the method, planners, simulation, ROS) imports from here;
nothing here imports from above (the contract in ``pyproject.toml``, checked by
``lint-imports`` in ``make test``).
"""

from .errors import (
    CometOptError,
    InputError,
    ParamsError,
    ProblemError,
    SolverError,
    SolverNotFound,
    UsageError,
)
from .params import CONSTRAINT_MODES, GROUP_RULES, CometParams, require_positive
from .planning import Command, KnownGroup, Observation, Planner
from .problem import MODES, ZONE_KINDS, DeviationProblem, DeviationResult, Zone
from .types import Face, Group, Person, RobotState, as_vector, wrap_angle

__all__ = [
    "CometOptError", "InputError", "ParamsError", "ProblemError", "SolverError",
    "SolverNotFound", "UsageError", "CONSTRAINT_MODES", "GROUP_RULES", "CometParams",
    "require_positive", "Command", "KnownGroup", "Observation", "Planner", "MODES",
    "ZONE_KINDS", "DeviationProblem", "DeviationResult", "Zone", "Face", "Group", "Person",
    "RobotState", "as_vector", "wrap_angle",
]
