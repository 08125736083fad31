"""Every tunable constant of the method in one validated dataclass (SPEC §2-6).

The defaults and the reasoning behind the cohesion constants are documented in
``docs/method.md`` ("Cohesion defaults"); every API takes a :class:`CometParams` so that any
constant can be overridden explicitly.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import ParamsError

__all__ = ["CometParams", "ParamsError", "CONSTRAINT_MODES", "GROUP_RULES",
           "require_positive"]

CONSTRAINT_MODES = ("endpoint", "path")
#: Names of the group rules (SPEC §2); ``paper`` is eqs. 5-6 exactly.
GROUP_RULES = ("paper", "heading", "persistent")


def require_positive(settings: Any, names: tuple[str, ...], where: str) -> None:
    """Raise :class:`ParamsError` naming ``where.name`` unless each field is finite and > 0.

    The one check behind the settings dataclasses (filters, simulator, robot limits).
    """
    for name in names:
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                not (math.isfinite(value) and value > 0):
            raise ParamsError(f"{where}.{name}: must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class CometParams:
    """Parameters of grouping, cohesion, freezing zones and deviation.

    Attributes
    ----------
    gamma : float
        Gamma of eqs. 5-6, the grouping distance threshold (m).
    lookahead : float
        Prediction time of eq. 6 (s); the paper's implicit 1 s.
    static_speed : float
        Speed below which a person counts as static (m/s).
    rule : str
        Group rule (SPEC §2): ``paper`` (eqs. 5-6), ``heading`` (adds ``max_heading_diff``).
    max_heading_diff : float
        Heading bound of the ``heading`` rule (rad).
    K_p, K_w, K_s, K_i : float
        Weights of the proximity, walking-speed, size and interaction features (eqs. 8-11).
    eta : float
        The "large constant" of eq. 9 used for static groups.
    tau_low, tau_high : float
        Cohesion level thresholds: low if ``C_tot < tau_low``, high if ``C_tot >= tau_high``.
    t_h : float
        Freezing-zone prediction horizon (s), eq. 13.
    sensing_x_min, sensing_x_max, sensing_y_max : float
        Frozone sensing box in the robot frame (m), SPEC §4.
    inflation : float
        Robot radius + person radius (m), SPEC §5.
    inflation_sides : int
        Sides of the regular polygon used for inflation (>= 3).
    constraint : str
        ``endpoint`` (the paper) or ``path`` (SPEC §6).
    fallback_max_cohesion : float
        Only groups with cohesion at most this are fallback candidates (``inf``: no cap).
    """

    gamma: float = 1.5
    lookahead: float = 1.0
    static_speed: float = 0.1
    rule: str = "paper"
    max_heading_diff: float = math.radians(30.0)
    K_p: float = 1.0
    K_w: float = 1.0
    K_s: float = 0.5
    K_i: float = 1.0
    eta: float = 3.0
    tau_low: float = 3.0
    tau_high: float = 5.0
    t_h: float = 1.0
    sensing_x_min: float = 0.5
    sensing_x_max: float = 5.5
    sensing_y_max: float = 2.0
    inflation: float = 0.5
    inflation_sides: int = 8
    constraint: str = "endpoint"
    fallback_max_cohesion: float = math.inf

    def __post_init__(self) -> None:
        positive = ("gamma", "lookahead", "t_h", "sensing_y_max")
        non_negative = ("static_speed", "K_p", "K_w", "K_s", "K_i", "eta", "inflation",
                        "max_heading_diff")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("rule", "constraint"):
                if not isinstance(value, str):
                    raise ParamsError(f"params.{f.name}: expected a string, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamsError(f"params.{f.name}: expected a number, got {value!r}")
            if f.name == "fallback_max_cohesion":
                if math.isnan(value):
                    raise ParamsError("params.fallback_max_cohesion: must not be NaN")
                continue
            if not math.isfinite(value):
                raise ParamsError(f"params.{f.name}: must be finite, got {value!r}")
            if f.name in positive and value <= 0:
                raise ParamsError(f"params.{f.name}: must be > 0, got {value!r}")
            if f.name in non_negative and value < 0:
                raise ParamsError(f"params.{f.name}: must be >= 0, got {value!r}")
        if int(self.inflation_sides) != self.inflation_sides or self.inflation_sides < 3:
            raise ParamsError(
                f"params.inflation_sides: must be an integer >= 3, got {self.inflation_sides!r}")
        object.__setattr__(self, "inflation_sides", int(self.inflation_sides))
        if self.sensing_x_max <= self.sensing_x_min:
            raise ParamsError("params.sensing_x_max: must be greater than sensing_x_min")
        if self.tau_high < self.tau_low:
            raise ParamsError("params.tau_high: must be >= tau_low")
        if self.constraint not in CONSTRAINT_MODES:
            raise ParamsError(
                f"params.constraint: must be one of {CONSTRAINT_MODES}, got {self.constraint!r}")
        if self.rule not in GROUP_RULES:
            raise ParamsError(f"params.rule: must be one of {GROUP_RULES}, got {self.rule!r}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, where: str = "params") -> CometParams:
        """Build from a mapping (JSON ``params``), rejecting unknown keys by name."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ParamsError(f"{where}: expected an object, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ParamsError(f"{where}.{key}: unknown parameter")
        values = dict(data)
        if values.get("fallback_max_cohesion", 0) is None:
            values["fallback_max_cohesion"] = math.inf
        try:
            return cls(**values)
        except ParamsError as exc:
            raise ParamsError(str(exc).replace("params.", f"{where}.", 1)) from None

    def with_(self, **changes: Any) -> CometParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
