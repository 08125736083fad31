"""What every planner sees, returns and is built from.

A planner is any object with ``step(observation) -> Command`` (the CrowdNav / do-mpc style: one
verb for the loop; :mod:`comet_opt.core.planning` defines both types). The simulator builds one
fresh planner per trial through a factory ``factory(context) -> Planner`` (see
:mod:`comet_opt.planners.registry`), so planners may keep state between steps (warm starts,
filters, a fallback commitment) without a ``reset``.

A built-in planner is a :class:`BasePlanner` with a typed :class:`PlannerOptions` dataclass:
one set of defaults, validated once, which the simulator, the command line
(``--planner-option NAME.KEY=VALUE``) and the ROS parameters all map onto; an unknown key is
an error naming the key and the closest valid one.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from comet_opt.core.errors import InputError
from comet_opt.core.params import CometParams
from comet_opt.core.planning import Command, KnownGroup, Observation, Planner
from comet_opt.models.profiles import RobotProfile

__all__ = ["Command", "KnownGroup", "Observation", "Planner", "PlannerContext",
           "PlannerOptions", "BasePlanner", "GROUPINGS"]

#: Where a CoMet planner's groups come from: ``auto`` (the observation's known groups when it
#: carries any, else classified), ``oracle`` (the observation's, required) or ``perceived``
#: (always classified from positions and velocities, SPEC §2).
GROUPINGS = ("auto", "oracle", "perceived")


@dataclass(frozen=True)
class PlannerContext:
    """Everything a planner factory needs to build a planner for one trial.

    Attributes
    ----------
    robot : RobotProfile
        The one robot model: speed and acceleration limits, radius (the simulator, the MPC,
        DWA and the ROS node all read it).
    dt : float
        Control period (s).
    params : CometParams
    person_radius : float
        Body radius (m) of a person whose :class:`~comet_opt.core.types.Person` has none.
    seed : int
    options : mapping
        Raw options for the planner (parsed by its :class:`PlannerOptions`).
    """

    robot: RobotProfile
    dt: float
    params: CometParams = field(default_factory=CometParams)
    person_radius: float = 0.3
    seed: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def limits(self) -> RobotProfile:
        """Deprecated alias of :attr:`robot` (0.1.x)."""
        return self.robot


def _close(key: str, names: list[str]) -> str:
    near = difflib.get_close_matches(key, names, n=1)
    return f" (did you mean {near[0]!r}?)" if near else f"; valid: {', '.join(sorted(names))}"


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """``value`` as the annotated type ``hint``: strings from the command line are parsed."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            if type(None) in args:
                return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _coerce(value, inner[0], where)
        return value
    if hint is bool:
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                raise InputError(f"{where}: expected an integer, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                int(value) != value:
            raise InputError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if hint is float:
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise InputError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise InputError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise InputError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        return options_from_mapping(hint, value, where)
    return value


def options_from_mapping(cls: type, data: Mapping[str, Any] | None, where: str) -> Any:
    """An instance of the dataclass ``cls`` from a mapping of overrides.

    Keys may be nested mappings (``{"dwa": {"predict_time": 4}}``) or dotted
    (``{"dwa.predict_time": "4"}``); values may be strings (command line) and are converted to
    the field's annotated type. An unknown key raises :class:`InputError` naming ``where.key``
    and the closest valid key; the dataclass's own validation then runs as usual.
    """
    if data is None:
        return cls()
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise InputError(f"{where}: expected a mapping of options, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    nested: dict[str, dict[str, Any]] = {}
    values: dict[str, Any] = {}
    for key, val in data.items():
        if not isinstance(key, str):
            raise InputError(f"{where}: option names must be strings, got {key!r}")
        head, _, rest = key.partition(".")
        if head not in names:
            raise InputError(f"{where}.{head}: unknown option{_close(head, names)}")
        if rest:
            nested.setdefault(head, {})[rest] = val
        else:
            values[head] = val
    for head, sub in nested.items():
        base = values.get(head)
        if base is None:
            values[head] = sub
        elif isinstance(base, Mapping):
            values[head] = {**base, **sub}
        else:
            values[head] = dataclasses.replace(base, **{k: v for k, v in sub.items()})
    out = {k: _coerce(v, hints[k], f"{where}.{k}") for k, v in values.items()}
    try:
        return cls(**out)
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class PlannerOptions:
    """Base of every planner's options: a frozen dataclass parsed by
    :func:`options_from_mapping` (:meth:`from_mapping`)."""

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, where: str = "options"):
        return options_from_mapping(cls, data, where)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class BasePlanner:
    """A built-in planner: ``Options`` (a :class:`PlannerOptions` subclass), built from a
    :class:`PlannerContext` by :meth:`from_context`, stepping with ``step(observation)``.

    ``scene`` is the :class:`~comet_opt.method.scene.ScenePlan` the last step acted on (None
    for planners without a deviation layer).
    """

    Options: ClassVar[type[PlannerOptions]] = PlannerOptions
    #: Registry name, used in error messages.
    name: ClassVar[str] = "planner"

    def __init__(self, context: PlannerContext, options: PlannerOptions | None = None) -> None:
        self.context = context
        self.robot = context.robot
        self.options = self.Options() if options is None else options
        self.scene = None

    @classmethod
    def from_context(cls, context: PlannerContext):
        """A fresh planner with ``context.options`` parsed by :attr:`Options`."""
        return cls(context, cls.Options.from_mapping(context.options, where=cls.name))

    def step(self, observation: Observation) -> Command:  # pragma: no cover - abstract
        raise NotImplementedError


def __getattr__(name: str):
    if name == "RobotLimits":
        import warnings

        warnings.warn("RobotLimits is replaced by comet_opt.models.profiles.RobotProfile "
                      "(the one robot model); use RobotLimits -> RobotProfile", DeprecationWarning,
                      stacklevel=2)
        return _robot_limits
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _robot_limits(max_v: float, max_omega: float, max_accel: float, max_alpha: float,
                  radius: float, min_v: float = 0.0) -> RobotProfile:
    """0.1.x's ``RobotLimits(...)``: the same numbers as a :class:`RobotProfile`."""
    return RobotProfile("custom", max_v, max_omega, max_accel, max_alpha, radius,
                        source="RobotLimits (0.1.x compatibility)")
