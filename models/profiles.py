"""Robot profiles: speed and acceleration limits, size and command interface, with sources.

A :class:`RobotProfile` is data. The built-in ones (:data:`PROFILES`) cite where every number
comes from (``/work/shared/NOTES.md``, "TurtleBot conventions"); where no acceleration limit is
published for a robot, a conservative value is chosen and its ``source`` says so. A user adds a
robot with :func:`load_profile_yaml`::

    name: my_robot
    max_v: 0.5          # m/s
    max_omega: 1.5      # rad/s
    max_accel: 0.5      # m/s^2
    max_alpha: 2.0      # rad/s^2
    radius: 0.2         # m
    cmd_topic: /cmd_vel
    cmd_type: TwistStamped   # or Twist
    source: "measured on our robot, 2026-01"
    max_reverse: 0.1    # m/s, optional (default 0: never reverse)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

__all__ = ["RobotProfile", "PROFILES", "get_profile", "load_profile_yaml", "CMD_TYPES"]

CMD_TYPES = ("Twist", "TwistStamped")


@dataclass(frozen=True)
class RobotProfile:
    """Limits and interface of one robot (SI units).

    Attributes
    ----------
    name : str
    max_v : float
        Largest forward speed ``|v|`` (m/s), > 0.
    max_omega : float
        Largest angular speed ``|omega|`` (rad/s), > 0.
    max_accel : float
        Largest linear acceleration ``|a|`` (m/s^2), > 0 (also used for braking).
    max_alpha : float
        Largest angular acceleration ``|alpha|`` (rad/s^2), > 0.
    radius : float
        Radius of the circle that contains the footprint (m), > 0.
    cmd_topic : str
        Velocity command topic.
    cmd_type : {"Twist", "TwistStamped"}
        ``geometry_msgs`` message type on ``cmd_topic``.
    source : str
        Where the numbers come from.
    max_reverse : float
        Largest reverse speed (m/s), ``0 <= max_reverse <= max_v``; default 0 (the robot never
        drives backwards). The MPC lets the robot back away from a zone or a person walking into
        it at up to this speed (``MPCSettings.v_min = None``).
    """

    name: str
    max_v: float
    max_omega: float
    max_accel: float
    max_alpha: float
    radius: float
    cmd_topic: str = "/cmd_vel"
    cmd_type: str = "TwistStamped"
    source: str = ""
    max_reverse: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("profile.name: must be a non-empty string")
        for f in ("max_v", "max_omega", "max_accel", "max_alpha", "radius"):
            val = getattr(self, f)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or \
                    not math.isfinite(val) or val <= 0:
                raise ValueError(f"profile.{f}: must be a finite number > 0, got {val!r}")
            object.__setattr__(self, f, float(val))
        rev = self.max_reverse
        if isinstance(rev, bool) or not isinstance(rev, (int, float)) or \
                not math.isfinite(rev) or not 0.0 <= rev <= self.max_v:
            raise ValueError(f"profile.max_reverse: must be a finite number in [0, max_v], "
                             f"got {rev!r}")
        object.__setattr__(self, "max_reverse", float(rev))
        if not isinstance(self.cmd_topic, str) or not self.cmd_topic:
            raise ValueError("profile.cmd_topic: must be a non-empty string")
        if self.cmd_type not in CMD_TYPES:
            raise ValueError(f"profile.cmd_type: must be one of {CMD_TYPES}, "
                             f"got {self.cmd_type!r}")
        if not isinstance(self.source, str):
            raise ValueError("profile.source: must be a string")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobotProfile:
        """Build from a mapping; unknown or missing keys raise a ValueError naming them."""
        if not isinstance(data, Mapping):
            raise ValueError("profile: expected a mapping of fields")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"profile.{unknown[0]}: unknown field (known: {sorted(names)})")
        required = ("name", "max_v", "max_omega", "max_accel", "max_alpha", "radius")
        for f in required:
            if f not in data:
                raise ValueError(f"profile.{f}: missing")
        return cls(**dict(data))


# Acceleration choice for the TurtleBot 3 and 4, which publish none in NOTES: Nav2's default
# velocity_smoother limits, shipped unchanged in turtlebot4_navigation and
# turtlebot3_navigation2 (max_accel [2.5, 0, 3.2]), are planner ceilings, not motor data; we take
# 1.0 m/s^2 (40 % of it) and 2.0 rad/s^2 (62 %), well inside them and above the Kobuki's
# measured 0.3 m/s^2, so that braking from top speed takes under 0.5 s (inside the 2 s horizon).
# Reverse speed: every built-in robot is a differential drive that can drive backwards, but none
# has rear-facing sensing, so backing away is allowed only slowly: 0.1 m/s [choice].
_REVERSE = 0.1
_REVERSE_CHOICE = ("; reverse 0.1 m/s chosen (differential drive, no rear sensing: backing away "
                   "slowly only)")
_ACCEL_CHOICE = ("acceleration not published: 1.0 m/s^2 and 2.0 rad/s^2 chosen conservatively "
                 "below Nav2's default velocity_smoother limits [2.5 m/s^2, 3.2 rad/s^2] "
                 "(read, turtlebot*_navigation configs)")

PROFILES: Mapping[str, RobotProfile] = MappingProxyType({p.name: p for p in (
    RobotProfile(
        "turtlebot4", max_v=0.46, max_omega=1.9, max_accel=1.0, max_alpha=2.0, radius=0.1715,
        cmd_topic="/cmd_vel", cmd_type="TwistStamped",
        source="NOTES.md (TurtleBot 4 on Jazzy: /cmd_vel TwistStamped, 0.46 m/s outside safe "
               "mode, 1.9 rad/s); radius: Create 3 base diameter 343 mm (read); "
               + _ACCEL_CHOICE + _REVERSE_CHOICE, max_reverse=_REVERSE),
    RobotProfile(
        "turtlebot4_safe", max_v=0.31, max_omega=1.9, max_accel=1.0, max_alpha=2.0,
        radius=0.1715, cmd_topic="/cmd_vel", cmd_type="TwistStamped",
        source="NOTES.md (TurtleBot 4 safe mode 0.31 m/s, 1.9 rad/s, /cmd_vel TwistStamped); "
               + _ACCEL_CHOICE + _REVERSE_CHOICE, max_reverse=_REVERSE),
    RobotProfile(
        "turtlebot3_burger", max_v=0.22, max_omega=2.84, max_accel=1.0, max_alpha=2.0,
        radius=0.105, cmd_topic="/cmd_vel", cmd_type="TwistStamped",
        source="NOTES.md (TurtleBot 3 burger: cmd_vel TwistStamped, 0.22 m/s, 2.84 rad/s); "
               "radius: circle around the 138 x 178 mm footprint (read); " + _ACCEL_CHOICE
               + _REVERSE_CHOICE, max_reverse=_REVERSE),
    RobotProfile(
        "turtlebot3_waffle", max_v=0.26, max_omega=1.82, max_accel=1.0, max_alpha=2.0,
        radius=0.22, cmd_topic="/cmd_vel", cmd_type="TwistStamped",
        source="NOTES.md (TurtleBot 3 waffle: cmd_vel TwistStamped, 0.26 m/s, 1.82 rad/s); "
               "radius: circle around the 281 x 306 mm footprint (read); " + _ACCEL_CHOICE
               + _REVERSE_CHOICE, max_reverse=_REVERSE),
    RobotProfile(
        "turtlebot2", max_v=0.7, max_omega=3.14, max_accel=0.3, max_alpha=3.5, radius=0.177,
        cmd_topic="commands/velocity", cmd_type="Twist",
        source="NOTES.md (TurtleBot 2 / Kobuki: commands/velocity as plain Twist, 0.7 m/s, "
               "3.14 rad/s, accel ~0.3 m/s^2 and 3.5 rad/s^2, 0.6 s command timeout); "
               "radius: Kobuki diameter 354 mm (read)" + _REVERSE_CHOICE, max_reverse=_REVERSE),
)})


def get_profile(name: str) -> RobotProfile:
    """The built-in profile ``name``; a KeyError (:class:`~comet_opt.core.errors.UnknownName`)
    lists the known names."""
    from comet_opt.core.errors import UnknownName

    if not isinstance(name, str) or name not in PROFILES:
        raise UnknownName(f"profile {name!r:.40} is unknown; known: {', '.join(PROFILES)}")
    return PROFILES[name]


def load_profile_yaml(path: str | Path) -> RobotProfile:
    """Read one profile from a YAML mapping (module docstring); errors name the field.

    Needs ``pyyaml`` (extra ``yaml``).
    """
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml is in the test extra
        raise ImportError("load_profile_yaml needs pyyaml: pip install 'comet-opt[yaml]'") \
            from exc
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"profile: {path} is not valid YAML: {exc}") from exc
    return RobotProfile.from_dict(data)
