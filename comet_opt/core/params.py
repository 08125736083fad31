"""Every tunable constant of the method in one validated dataclass (SPEC §2-6).

The defaults and the reasoning behind the cohesion constants are documented in
``docs/method.md`` ("Cohesion defaults"); every API takes a :class:`CometParams` so that any
constant can be overridden explicitly.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from .errors import ParamsError

__all__ = ["CometParams", "ParamsError", "CONSTRAINT_MODES", "GROUP_RULES", "BOUNDS",
           "require_positive", "real_number", "did_you_mean", "check_params"]

CONSTRAINT_MODES = ("endpoint", "path")
#: Names of the group rules (SPEC §2); ``paper`` is eqs. 5-6 exactly.
GROUP_RULES = ("paper", "heading", "persistent")


def require_positive(settings: Any, names: tuple[str, ...], where: str) -> None:
    """Raise :class:`ParamsError` naming ``where.name`` unless each field is finite and > 0.

    The one check behind the settings dataclasses (filters, simulator, robot limits).
    """
    for name in names:
        value = getattr(settings, name)
        x = real_number(value, f"{where}.{name}")
        if not (math.isfinite(x) and x > 0):
            raise ParamsError(f"{where}.{name}: must be a finite number > 0, got {_show(value)}")


#: Physical bounds of every numeric parameter, ``name: (low, high, low_open)``: a value must
#: be finite with ``low <= value <= high`` (``low < value`` when ``low_open``). Lengths in m,
#: times in s, speeds in m/s, angles in rad; documented in docs/method.md ("Input limits").
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "gamma": (0.0, 100.0, True),
    "lookahead": (0.0, 60.0, True),
    "static_speed": (0.0, 10.0, False),
    "max_heading_diff": (0.0, math.pi, False),
    "K_p": (0.0, 1e6, False), "K_w": (0.0, 1e6, False), "K_s": (0.0, 1e6, False),
    "K_i": (0.0, 1e6, False), "eta": (0.0, 1e6, False),
    "tau_low": (-1e6, 1e6, False), "tau_high": (-1e6, 1e6, False),
    "t_h": (0.0, 60.0, True),
    "sensing_x_min": (-1e3, 1e3, False), "sensing_x_max": (-1e3, 1e3, False),
    "sensing_y_max": (0.0, 1e3, True),
    "inflation": (0.0, 100.0, False),
    "inflation_sides": (3, 64, False),
}


def _show(value: Any, limit: int = 40) -> str:
    """A short ``repr`` for error messages (one line, at most ``limit`` characters)."""
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a hostile __repr__ must not replace the message
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _show_key(key: Any) -> str:
    text = key if isinstance(key, str) else repr(key)
    return text if len(text) <= 40 else text[:37] + "..."


def did_you_mean(key: Any, known: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` naming the closest of ``known`` to ``key`` (or ``""``)."""
    import difflib

    if not isinstance(key, str) or len(key) > 100:
        return ""
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def real_number(value: Any, name: str, error: type[Exception] = ParamsError) -> float:
    """``value`` as a float: any real number (Python or numpy, not bool), finite or not.

    Raises ``error`` naming ``name`` for other types and for integers too large for a float.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error(f"{name}: expected a number, got {_show(value)}")
    try:
        return float(value)
    except (OverflowError, ValueError, TypeError):
        raise error(f"{name}: out of range, got {_show(value)}") from None


def _checked(name: str, value: Any) -> float | int:
    where = f"params.{name}"
    x = real_number(value, where)
    if name == "fallback_max_cohesion":
        if math.isnan(x):
            raise ParamsError(f"{where}: must not be NaN")
        return x
    if not math.isfinite(x):
        raise ParamsError(f"{where}: must be finite, got {_show(value)}")
    lo, hi, open_lo = BOUNDS[name]
    if (x <= lo if open_lo else x < lo) or x > hi:
        what = f"in ({lo:g}, {hi:g}]" if open_lo else f"in [{lo:g}, {hi:g}]"
        if name == "inflation_sides":
            what = f"an integer {what}"
        raise ParamsError(f"{where}: must be {what}, got {_show(value)}")
    if name == "inflation_sides":
        if x != int(x):
            raise ParamsError(f"{where}: must be an integer in [3, 64], got {_show(value)}")
        return int(x)
    return x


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
        Sides of the regular polygon used for inflation (3 to 64).

    Every number is checked to be finite and within the physical bounds of :data:`BOUNDS`
    (numpy scalars such as ``np.float32`` are accepted and stored as Python numbers).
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
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("rule", "constraint"):
                if not isinstance(value, str):
                    raise ParamsError(f"params.{f.name}: expected a string, got {_show(value)}")
                continue
            object.__setattr__(self, f.name, _checked(f.name, value))
        if self.sensing_x_max <= self.sensing_x_min:
            raise ParamsError("params.sensing_x_max: must be greater than sensing_x_min")
        if self.tau_high < self.tau_low:
            raise ParamsError("params.tau_high: must be >= tau_low")
        if self.constraint not in CONSTRAINT_MODES:
            raise ParamsError(f"params.constraint: must be one of {CONSTRAINT_MODES}, "
                              f"got {_show(self.constraint)}")
        if self.rule not in GROUP_RULES:
            raise ParamsError(f"params.rule: must be one of {GROUP_RULES}, got {_show(self.rule)}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, where: str = "params") -> CometParams:
        """Build from a mapping (JSON ``params``), rejecting unknown keys by name."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ParamsError(f"{where}: expected an object, got {type(data).__name__}")
        known = [f.name for f in fields(cls)]
        for key in data:
            if key not in known:
                raise ParamsError(f"{where}.{_show_key(key)}: unknown parameter"
                                  f"{did_you_mean(key, known)}")
        values = dict(data)
        if values.get("fallback_max_cohesion", 0) is None:
            values["fallback_max_cohesion"] = math.inf
        try:
            return cls(**values)
        except ParamsError as exc:
            raise ParamsError(str(exc).replace("params.", f"{where}.", 1)) from None

    def with_(self, **changes: Any) -> CometParams:
        """A copy with some fields changed (validated again)."""
        known = [f.name for f in fields(self)]
        for key in changes:
            if key not in known:
                raise ParamsError(f"params.{_show_key(key)}: unknown parameter"
                                  f"{did_you_mean(key, known)}")
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_params(params: CometParams | None, name: str = "params") -> CometParams:
    """``params`` (None: the defaults) when it is a :class:`CometParams`, else a
    :class:`ParamsError` naming ``name``."""
    if params is None:
        return CometParams()
    if not isinstance(params, CometParams):
        raise ParamsError(f"{name}: expected CometParams, got {type(params).__name__}")
    return params
