"""The ``comet_planner`` node's parameters as one validated dataclass.

ROS parameters are flat names (``comet.gamma``, ``tracker.gate``); a YAML file nests them
(``comet: {gamma: 1.5}``). :meth:`PlannerNodeSettings.from_parameters` takes the flat mapping
that the node reads from its parameters (or that :func:`flatten_ros_yaml` makes from a config
file) and validates everything at start-up; every error is a :class:`SettingsError` whose
message starts with the parameter's name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from comet_opt.core.params import CometParams, ParamsError
from comet_opt.models.profiles import CMD_TYPES, PROFILES, RobotProfile, get_profile
from comet_opt.planners.steering import DeviationOptions

from .tracking import PoseTrackerSettings

__all__ = ["SettingsError", "PlannerNodeSettings", "DEFAULTS", "PEOPLE_SOURCES", "TRIGGERS",
           "NODE_NAME", "flatten_ros_yaml", "declared_defaults"]

NODE_NAME = "comet_planner"
PEOPLE_SOURCES = ("pose_array", "rgbd", "none")
TRIGGERS = ("timer", "odometry")


class SettingsError(ValueError):
    """A node parameter is missing, of the wrong type or out of range; the message names it."""


#: Every node parameter but the ``comet.*`` and ``tracker.*`` groups, with its default.
#: Limits of 0.0 mean "from the robot profile".
DEFAULTS: Mapping[str, Any] = {
    "robot_profile": "turtlebot4",
    "max_v": 0.0,
    "max_omega": 0.0,
    "max_accel": 0.0,
    "max_alpha": 0.0,
    "robot_radius": 0.0,
    "allow_reverse": False,
    "planner": "dwa-comet",
    "solver": "exact",
    # the planners' one default (comet_opt.planners.steering.DeviationOptions): 60 deg
    "max_deviation": DeviationOptions().max_deviation,
    "person_radius": 0.3,
    "rate": 20.0,
    "trigger": "timer",
    "cmd_topic": "",
    "cmd_type": "",
    "cmd_frame_id": "base_link",
    "frame_id": "odom",
    "odom_topic": "odom",
    "goal_topic": "goal_pose",
    "people_source": "pose_array",
    "people_topic": "people",
    "color_topic": "camera/color/image_raw",
    "depth_topic": "camera/depth/image_raw",
    "camera_info_topic": "camera/color/camera_info",
    "estop_topic": "emergency_stop",
    "markers_topic": "comet/markers",
    "status_topic": "diagnostics",
    "odom_timeout": 0.5,
    "people_timeout": 1.0,
    "goal_tolerance": 0.3,
    # bounded work per people message (comet_opt_ros.tracking.bound_detections)
    "people_range": 8.0,
    "max_people": 64,
}

_COMET_FIELDS = tuple(f.name for f in fields(CometParams))
_TRACKER_FIELDS = tuple(f.name for f in fields(PoseTrackerSettings))


def declared_defaults() -> dict[str, Any]:
    """Every parameter the node declares, flat, with its default value."""
    out = dict(DEFAULTS)
    c = CometParams()
    for name in _COMET_FIELDS:
        value = getattr(c, name)
        out[f"comet.{name}"] = value
    t = PoseTrackerSettings()
    for name in _TRACKER_FIELDS:
        out[f"tracker.{name}"] = getattr(t, name)
    return out


def _string(values: Mapping[str, Any], name: str, choices: tuple[str, ...] | None = None,
            allow_empty: bool = True) -> str:
    val = values[name]
    if not isinstance(val, str):
        raise SettingsError(f"{name}: expected a string, got {val!r}")
    if not allow_empty and not val:
        raise SettingsError(f"{name}: must not be empty")
    if choices is not None and val not in choices:
        raise SettingsError(f"{name}: must be one of {', '.join(choices)}; got {val!r}")
    return val


def _number(values: Mapping[str, Any], name: str, minimum: float | None = None,
            strict: bool = True, allow_inf: bool = False) -> float:
    val = values[name]
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise SettingsError(f"{name}: expected a number, got {val!r}")
    val = float(val)
    if math.isnan(val) or (math.isinf(val) and not allow_inf):
        raise SettingsError(f"{name}: must be finite, got {val!r}")
    if minimum is not None and (val <= minimum if strict else val < minimum):
        raise SettingsError(f"{name}: must be {'>' if strict else '>='} {minimum}, got {val!r}")
    return val


def _count(values: Mapping[str, Any], name: str, lo: int, hi: int) -> int:
    val = values[name]
    if isinstance(val, bool) or not isinstance(val, int):
        raise SettingsError(f"{name}: expected an integer, got {val!r}")
    if not lo <= val <= hi:
        raise SettingsError(f"{name}: must be in [{lo}, {hi}], got {val!r}")
    return val


def _bool(values: Mapping[str, Any], name: str) -> bool:
    val = values[name]
    if not isinstance(val, bool):
        raise SettingsError(f"{name}: expected true or false, got {val!r}")
    return val


@dataclass(frozen=True)
class PlannerNodeSettings:
    """Validated settings of the ``comet_planner`` node (``docs/ros.md`` lists each one)."""

    profile: RobotProfile
    allow_reverse: bool
    robot_radius: float
    planner: str
    solver: str
    max_deviation: float | None
    person_radius: float
    rate: float
    trigger: str
    cmd_topic: str
    cmd_stamped: bool
    cmd_frame_id: str
    frame_id: str
    topics: Mapping[str, str]
    people_source: str
    odom_timeout: float
    people_timeout: float
    goal_tolerance: float
    people_range: float
    max_people: int
    comet: CometParams
    tracker: PoseTrackerSettings
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def limits(self) -> RobotProfile:
        """The command limits: the robot profile (the one robot model)."""
        return self.profile

    @property
    def period(self) -> float:
        """Nominal command period ``1 / rate`` (s)."""
        return 1.0 / self.rate

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> PlannerNodeSettings:
        """Validate a flat mapping of parameters (missing names take their defaults).

        Unknown names raise (a typo in a YAML file must not pass silently), except the
        parameters every ROS 2 node has (``use_sim_time``, ``qos_overrides.*``, ...).
        """
        defaults = declared_defaults()
        merged: dict[str, Any] = dict(defaults)
        for key, val in values.items():
            if key in ("use_sim_time", "start_type_description_service") or \
                    key.startswith("qos_overrides."):
                continue
            if key not in defaults:
                raise SettingsError(f"{key}: unknown parameter of {NODE_NAME}")
            merged[key] = val

        profile_name = _string(merged, "robot_profile")
        explicit = {k: _number(merged, k, 0.0, strict=False)
                    for k in ("max_v", "max_omega", "max_accel", "max_alpha", "robot_radius")}
        if profile_name:
            try:
                base = get_profile(profile_name)
            except KeyError:
                raise SettingsError(f"robot_profile: unknown profile {profile_name!r}; known: "
                                    f"{', '.join(PROFILES)} (or '' with explicit limits)") \
                    from None
        else:
            missing = [k for k, v in explicit.items() if v <= 0.0]
            if missing:
                raise SettingsError(f"{missing[0]}: must be > 0 when robot_profile is ''")
            base = None
        fields_ = {"max_v": "max_v", "max_omega": "max_omega", "max_accel": "max_accel",
                   "max_alpha": "max_alpha", "robot_radius": "radius"}
        prof = {pf: (explicit[k] if explicit[k] > 0 else getattr(base, pf))
                for k, pf in fields_.items()}
        cmd_type = _string(merged, "cmd_type", ("",) + CMD_TYPES)
        cmd_topic = _string(merged, "cmd_topic")
        profile = RobotProfile(
            profile_name or "custom", prof["max_v"], prof["max_omega"], prof["max_accel"],
            prof["max_alpha"], prof["radius"],
            cmd_topic=cmd_topic or (base.cmd_topic if base else "/cmd_vel"),
            cmd_type=cmd_type or (base.cmd_type if base else "TwistStamped"),
            max_reverse=min(base.max_reverse, prof["max_v"]) if base else 0.0,
            source=(base.source if base else "explicit node parameters")
            + ("; limits overridden by node parameters"
               if base and any(v > 0 for v in explicit.values()) else ""))

        planner = _string(merged, "planner", allow_empty=False)
        solver = _string(merged, "solver", allow_empty=False)
        max_dev = _number(merged, "max_deviation", 0.0, allow_inf=True)
        rate = _number(merged, "rate", 0.0)
        if rate > 1000.0:
            raise SettingsError(f"rate: must be <= 1000 Hz, got {rate!r}")
        topics = {}
        for key in ("odom_topic", "goal_topic", "people_topic", "color_topic", "depth_topic",
                    "camera_info_topic", "estop_topic", "markers_topic", "status_topic"):
            topics[key] = _string(merged, key, allow_empty=False)
        comet_values = {name: merged[f"comet.{name}"] for name in _COMET_FIELDS}
        try:
            comet = CometParams.from_mapping(comet_values, where="comet")
        except ParamsError as exc:
            raise SettingsError(str(exc)) from None
        tracker_values = {name: merged[f"tracker.{name}"] for name in _TRACKER_FIELDS}
        try:
            tracker = PoseTrackerSettings(**tracker_values)
        except ValueError as exc:
            raise SettingsError(str(exc)) from None
        return cls(
            profile=profile, allow_reverse=_bool(merged, "allow_reverse"),
            robot_radius=profile.radius, planner=planner,
            solver=solver, max_deviation=None if math.isinf(max_dev) else max_dev,
            person_radius=_number(merged, "person_radius", 0.0, strict=False), rate=rate,
            trigger=_string(merged, "trigger", TRIGGERS),
            cmd_topic=profile.cmd_topic, cmd_stamped=profile.cmd_type == "TwistStamped",
            cmd_frame_id=_string(merged, "cmd_frame_id"),
            frame_id=_string(merged, "frame_id", allow_empty=False), topics=topics,
            people_source=_string(merged, "people_source", PEOPLE_SOURCES),
            odom_timeout=_number(merged, "odom_timeout", 0.0),
            people_timeout=_number(merged, "people_timeout", 0.0),
            goal_tolerance=_number(merged, "goal_tolerance", 0.0),
            people_range=_number(merged, "people_range", 0.0),
            max_people=_count(merged, "max_people", 1, 5000),
            comet=comet, tracker=tracker, raw=merged)


def flatten_ros_yaml(data: Any, node_name: str = NODE_NAME) -> dict[str, Any]:
    """The flat parameters of ``node_name`` in a ROS 2 parameter file's content.

    The file has the form ``{node_name: {ros__parameters: {...}}}`` (``/**`` or a namespaced
    ``/ns/node_name`` also match); nested mappings become dotted names, as ``ros2 run
    --params-file`` reads them.
    """
    if not isinstance(data, Mapping):
        raise SettingsError("parameter file: expected a mapping of node names")
    section = None
    for key, val in data.items():
        if key in (node_name, f"/{node_name}", "/**") or str(key).endswith(f"/{node_name}"):
            section = val
            break
    if not isinstance(section, Mapping) or "ros__parameters" not in section:
        raise SettingsError(f"parameter file: no '{node_name}: ros__parameters:' section")
    params = section["ros__parameters"]
    if not isinstance(params, Mapping):
        raise SettingsError(f"{node_name}.ros__parameters: expected a mapping")
    out: dict[str, Any] = {}

    def walk(prefix: str, node: Mapping[str, Any]) -> None:
        for k, v in node.items():
            name = f"{prefix}{k}"
            if isinstance(v, Mapping):
                walk(f"{name}.", v)
            else:
                out[name] = v

    walk("", params)
    return out
