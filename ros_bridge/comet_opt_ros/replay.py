"""A recorded or ETH/UCY crowd replayed into the ``comet_planner`` node, its commands recorded.

``comet-opt replay-node`` (or ``comet_replay``, ``ros2 run comet_opt_ros comet_replay``; the
options are :mod:`comet_opt.commands.replay_node`'s)::

    comet-opt replay-node out/sim/figure_dwa-comet.mcap --out out/replay --speed 2
    comet-opt replay-node --sequence eth --robot turtlebot2 --out out/replay-eth

1. **The crowd** (:class:`Crowd`): the people messages (``geometry_msgs/PoseArray``) of an
   MCAP recording at their recorded times, with its first odometry as the start and its
   ``/goal_pose`` as the goal (:func:`crowd_from_recording`); or an ETH/UCY sequence through
   the ``replay`` scenario of the simulator, sampled at ``--people-rate``
   (:func:`crowd_from_sequence`).
2. **The node** runs as its own process, exactly what ``ros2 run comet_opt_ros comet_planner
   --ros-args --params-file FILE`` runs, with ``use_sim_time: true``: this process publishes
   ``/clock``, advancing it ``--speed`` times faster than the wall clock.
3. **The robot** is, by default, a simulated unicycle base
   (:class:`comet_opt_ros.fake_turtlebot.UnicycleBase`) that executes the node's commands and
   publishes the odometry (closed loop: the user sees what the node would do among these
   people). With ``--odom recorded`` the recording's own odometry is replayed instead (open
   loop: the node's commands along the recorded path, compared with the recorded ones).
   A recorded crowd does not react to the robot either way.
4. **Outputs** (a temporary folder moved into place at the end): ``replay.mcap`` (the node's
   commands, markers and diagnostics as received, with the odometry, ``/tf``, people and goal
   it was fed, stamped with the replay clock; MCAP ``ros2`` profile, schemas of
   :mod:`comet_opt.evaluation.ros2_schemas`), ``summary.json`` (:func:`check_commands`,
   :func:`closest_approach`, modes, states, stop reasons, goal) and ``node.log``.

Network: :func:`loopback_environment` fixes ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, drops
``ROS_STATIC_PEERS`` and draws a ``ROS_DOMAIN_ID`` unless one is set, before ``rclpy.init``;
the node's process inherits them.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.commands.replay_node import add_arguments, check_source

from .settings import NODE_NAME, PlannerNodeSettings, SettingsError, flatten_ros_yaml

__all__ = ["ReplayError", "PeopleFrame", "Crowd", "crowd_from_recording", "crowd_from_sequence",
           "check_commands", "closest_approach", "loopback_environment", "node_parameters",
           "config_file", "ROBOTS", "run", "main", "CLOCK_START", "BASE_RATE"]

#: TurtleBot models with a ``config/<robot>.yaml`` (the launch file's ``robot`` choices).
ROBOTS = ("turtlebot4", "turtlebot3_burger", "turtlebot3_waffle", "turtlebot2")
#: The replay clock starts here when the recording starts earlier (ROS time 0 means "no
#: clock yet" to a node with ``use_sim_time``); recording times are kept when they are later.
CLOCK_START = 1.0
#: Rate (Hz, replay clock) of ``/clock`` and of the simulated base's odometry.
BASE_RATE = 50.0
#: Simulated seconds replayed after the node reports the goal reached.
AFTER_GOAL = 1.0
#: Wall seconds the node has to exit after SIGINT before it is killed.
EXIT_WAIT = 5.0
#: Tolerance of the limit checks (the node's limiter works in floating point).
LIMIT_TOL = 1e-9

_PEOPLE_TYPE = "geometry_msgs/msg/PoseArray"
_ODOM_TYPE = "nav_msgs/msg/Odometry"
_GOAL_TYPE = "geometry_msgs/msg/PoseStamped"
_TWIST_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")


class ReplayError(ValueError):
    """Bad input for the replay: the message names the option or the file."""


# -- the crowd ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PeopleFrame:
    """One people message: recording time ``t`` (s), ``lag`` = ``t`` minus its header stamp
    (None when unstamped), the frame, positions ``(n, 2)`` and yaws ``(n,)`` (rad)."""

    t: float
    lag: float | None
    frame_id: str
    positions: np.ndarray
    yaws: np.ndarray


@dataclass(frozen=True)
class Crowd:
    """What a replay plays (module docstring, step 1).

    ``start`` is ``(x, y, heading)``; ``odometry`` rows are ``(t, x, y, heading, v, omega,
    lag)`` of the recorded odometry (empty for a sequence); ``commands`` rows ``(t, v,
    omega)`` of the recorded ``/cmd_vel`` (empty when absent).
    """

    source: str
    people: tuple[PeopleFrame, ...]
    start: tuple[float, float, float]
    goal: tuple[float, float]
    odometry: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    commands: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def t_begin(self) -> float:
        return self.people[0].t

    @property
    def t_end(self) -> float:
        return self.people[-1].t


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z)


def crowd_from_recording(path: str | os.PathLike, people_topic: str = "/people",
                         odom_topic: str = "/odom", goal: Sequence[float] | None = None,
                         start: Sequence[float] | None = None, need_odometry: bool = False,
                         frame_id: str = "odom") -> Crowd:
    """The crowd of an MCAP recording (``ros2`` profile, CDR messages).

    ``people_topic`` must carry ``geometry_msgs/msg/PoseArray`` in ``frame_id`` (or no frame);
    ``odom_topic`` (``nav_msgs/msg/Odometry``) gives the start (its last message at or before
    the first people message, else its first) unless ``start`` is given, and is required with
    ``need_odometry``; the goal is the first ``/goal_pose`` unless ``goal`` is given.

    Raises
    ------
    ReplayError
        Not a readable MCAP file, a missing topic or one of another type or frame (naming
        the file and the topic).
    """
    from geometry_msgs.msg import PoseArray, PoseStamped, Twist, TwistStamped
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.reader import make_reader
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    path = Path(path)
    if not path.is_file():
        raise ReplayError(f"RECORDING: {path} is not a file")
    wanted = {people_topic: (_PEOPLE_TYPE,), odom_topic: (_ODOM_TYPE,),
              "/goal_pose": (_GOAL_TYPE,), "/cmd_vel": _TWIST_TYPES}
    classes = {_PEOPLE_TYPE: PoseArray, _ODOM_TYPE: Odometry, _GOAL_TYPE: PoseStamped,
               _TWIST_TYPES[0]: Twist, _TWIST_TYPES[1]: TwistStamped}
    people: list[PeopleFrame] = []
    odom: list[tuple[float, ...]] = []
    goals: list[tuple[float, float]] = []
    commands: list[tuple[float, float, float]] = []
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None:
                raise ReplayError(f"{path}: not a readable MCAP recording (no summary; was "
                                  "it finished?)")
            topics = {c.topic: c for c in summary.channels.values()}
            if people_topic not in topics:
                raise ReplayError(f"{path}: no {people_topic} topic (--people-topic); it has "
                                  f"{', '.join(sorted(topics)) or 'no topics'}")
            for topic, channel in topics.items():
                if topic not in wanted:
                    continue
                schema = summary.schemas.get(channel.schema_id)
                name = schema.name if schema is not None else ""
                if name not in wanted[topic] or channel.message_encoding != "cdr":
                    raise ReplayError(f"{path}: {topic} is {name or 'schemaless'} "
                                      f"({channel.message_encoding}), expected "
                                      f"{' or '.join(wanted[topic])} (cdr)")
            types = {t: summary.schemas[c.schema_id].name for t, c in topics.items()
                     if t in wanted}
            for _, channel, message in reader.iter_messages(topics=list(types),
                                                            log_time_order=True):
                t = message.log_time * 1e-9
                msg = deserialize_message(message.data, classes[types[channel.topic]])
                if channel.topic == people_topic:
                    fr = msg.header.frame_id
                    if fr not in ("", frame_id):
                        raise ReplayError(f"{path}: {people_topic} is in frame {fr!r}; the "
                                          f"node takes people in {frame_id!r} (no tf2)")
                    P = np.array([(p.position.x, p.position.y) for p in msg.poses],
                                 float).reshape(-1, 2)
                    yaw = np.array([_yaw(p.orientation) for p in msg.poses], float)
                    ok = np.all(np.isfinite(P), axis=1)
                    stamp = _stamp(msg.header)
                    people.append(PeopleFrame(t, None if stamp == 0.0 else t - stamp, fr,
                                              P[ok], np.nan_to_num(yaw[ok])))
                elif channel.topic == odom_topic:
                    p, tw = msg.pose.pose, msg.twist.twist
                    stamp = _stamp(msg.header)
                    odom.append((t, p.position.x, p.position.y, _yaw(p.orientation),
                                 tw.linear.x, tw.angular.z, 0.0 if stamp == 0.0 else t - stamp))
                elif channel.topic == "/goal_pose":
                    goals.append((msg.pose.position.x, msg.pose.position.y))
                else:
                    tw = msg.twist if isinstance(msg, TwistStamped) else msg
                    commands.append((t, tw.linear.x, tw.angular.z))
    except ReplayError:
        raise
    except InvalidMagic:
        raise ReplayError(f"{path}: not an MCAP file (no MCAP magic at its start)") from None
    except (McapError, EOFError, ValueError, KeyError, OSError) as exc:
        raise ReplayError(f"{path}: not a readable MCAP recording ({exc})") from None
    if not people:
        raise ReplayError(f"{path}: {people_topic} has no messages")
    odometry = np.array(odom, float).reshape(-1, 7)
    odometry = odometry[np.all(np.isfinite(odometry), axis=1)]
    if (start is None or need_odometry) and len(odometry) == 0:
        why = "the open-loop replay (--odom recorded)" if need_odometry else \
            "the start pose (or give --start X Y HEADING)"
        raise ReplayError(f"{path}: no {odom_topic} messages (--odom-topic), needed for {why}")
    if start is None:
        k = max(int(np.searchsorted(odometry[:, 0], people[0].t, side="right")) - 1, 0)
        start = (odometry[k, 1], odometry[k, 2], odometry[k, 3])
    if goal is None:
        if not goals:
            raise ReplayError(f"{path}: no /goal_pose message; give --goal X Y")
        goal = goals[0]
    return Crowd(str(path), tuple(people), tuple(float(c) for c in start),
                 tuple(float(c) for c in goal), odometry,
                 np.array(commands, float).reshape(-1, 3))


def crowd_from_sequence(sequence: str, seed: int, data_dir: str | os.PathLike,
                        rate: float = 10.0, duration: float | None = None,
                        goal: Sequence[float] | None = None,
                        start: Sequence[float] | None = None) -> Crowd:
    """An ETH/UCY sequence as the ``replay`` scenario of the simulator draws it (window, start,
    goal and heading from ``seed``), the people interpolated at ``rate`` messages per second
    over ``duration`` s (default: the scenario's time limit, 60 s)."""
    from comet_opt.datasets import DatasetError
    from comet_opt.simulation.crowd import ReplayCrowdModel
    from comet_opt.simulation.scenario import replay

    if not Path(data_dir).is_dir():
        raise ReplayError(f"--data-dir: {data_dir} is not a directory")
    try:
        scenario = replay(sequence, seed, data_dir)
    except (DatasetError, OSError) as exc:
        raise ReplayError(f"--sequence {sequence}: {exc}") from None
    model = ReplayCrowdModel(scenario.crowd)
    span = scenario.time_limit if duration is None else min(duration, scenario.time_limit)
    frames = []
    for t in np.arange(0.0, span + 1e-9, 1.0 / rate):
        P, V = model.state_at(float(t))
        ok = np.all(np.isfinite(P), axis=1)
        V = np.nan_to_num(V[ok])
        frames.append(PeopleFrame(float(t), 0.0, "odom", P[ok],
                                  np.arctan2(V[:, 1], V[:, 0])))
    x, y = (float(c) for c in scenario.start)
    return Crowd(f"{sequence} (seed {seed}, t0 {scenario.crowd.t0:.1f} s of the sequence)",
                 tuple(frames),
                 tuple(float(c) for c in start) if start is not None
                 else (x, y, float(scenario.heading)),
                 tuple(float(c) for c in (scenario.goal if goal is None else goal)))


# -- checks (pure) -----------------------------------------------------------------------------
def check_commands(commands: np.ndarray, profile, period: float,
                   allow_reverse: bool = False) -> dict[str, Any]:
    """Whether every command ``(t, v, omega)`` (rows, in order) kept the profile's limits.

    Speed: ``0 <= v <= max_v`` (``-max_reverse <= v`` with ``allow_reverse``),
    ``|omega| <= max_omega``; acceleration between consecutive commands:
    ``|dv| <= max_accel * period``, ``|domega| <= max_alpha * period`` with the nominal period,
    as the node's limiter promises (``docs/ros.md``, Safety), except for a command that is
    exactly zero: stops are not limited in acceleration, by design. Returns the maxima, the
    number of violations and the first few (time and what).
    """
    C = np.asarray(commands, float).reshape(-1, 3)
    out: dict[str, Any] = {"count": int(len(C)), "within_limits": True, "violations": 0,
                           "first_violations": []}
    if len(C) == 0:
        return out
    v, w = C[:, 1], C[:, 2]
    v_lo = -profile.max_reverse if allow_reverse else 0.0
    bad: list[tuple[float, str]] = []
    finite = np.isfinite(v) & np.isfinite(w)
    for k in np.flatnonzero(~finite):
        bad.append((C[k, 0], "non-finite command"))
    for k in np.flatnonzero(finite & ((v > profile.max_v + LIMIT_TOL) |
                                      (v < v_lo - LIMIT_TOL))):
        bad.append((C[k, 0], f"v = {v[k]:.4f} m/s outside [{v_lo:g}, {profile.max_v:g}]"))
    for k in np.flatnonzero(finite & (np.abs(w) > profile.max_omega + LIMIT_TOL)):
        bad.append((C[k, 0], f"|omega| = {abs(w[k]):.4f} rad/s > {profile.max_omega:g}"))
    dv, dw = np.abs(np.diff(v)), np.abs(np.diff(w))
    stop = (v[1:] == 0.0) & (w[1:] == 0.0)
    dv_max, dw_max = profile.max_accel * period, profile.max_alpha * period
    for k in np.flatnonzero(~stop & (dv > dv_max * (1 + 1e-9) + LIMIT_TOL)):
        bad.append((C[k + 1, 0], f"|dv| = {dv[k]:.4f} m/s > {dv_max:.4f} per command"))
    for k in np.flatnonzero(~stop & (dw > dw_max * (1 + 1e-9) + LIMIT_TOL)):
        bad.append((C[k + 1, 0], f"|domega| = {dw[k]:.4f} rad/s > {dw_max:.4f} per command"))
    bad.sort()
    moving = ~stop
    out.update({
        "within_limits": not bad, "violations": len(bad),
        "first_violations": [{"t": round(t, 3), "what": what} for t, what in bad[:5]],
        "max_v": float(np.nanmax(v)), "min_v": float(np.nanmin(v)),
        "max_abs_omega": float(np.nanmax(np.abs(w))),
        "max_dv": float(np.max(dv[moving], initial=0.0)),
        "max_domega": float(np.max(dw[moving], initial=0.0)),
        "limits": {"max_v": profile.max_v, "min_v": v_lo, "max_omega": profile.max_omega,
                   "max_dv": dv_max, "max_domega": dw_max}})
    return out


def closest_approach(robot: np.ndarray, people: Sequence[PeopleFrame], contact: float
                     ) -> dict[str, Any]:
    """Smallest centre distance between the robot ``(t, x, y)`` rows (its path, times
    ascending, interpolated linearly) and the people of each frame within the path's time
    span; ``contact`` = robot radius + person radius: frames closer than it are counted."""
    R = np.asarray(robot, float).reshape(-1, 3)
    best = (math.inf, math.nan)
    contacts = 0
    if len(R) == 0:
        return {"min_distance": None, "at": None, "contact_frames": 0, "contact": contact}
    for fr in people:
        if fr.t < R[0, 0] - 1e-9 or fr.t > R[-1, 0] + 1e-9 or len(fr.positions) == 0:
            continue
        x = float(np.interp(fr.t, R[:, 0], R[:, 1]))
        y = float(np.interp(fr.t, R[:, 0], R[:, 2]))
        d = float(np.min(np.hypot(fr.positions[:, 0] - x, fr.positions[:, 1] - y)))
        contacts += d < contact
        if d < best[0]:
            best = (d, fr.t)
    if not math.isfinite(best[0]):
        return {"min_distance": None, "at": None, "contact_frames": 0, "contact": contact}
    return {"min_distance": best[0], "at": best[1], "contact_frames": int(contacts),
            "contact": contact}


# -- environment and parameters ----------------------------------------------------------------
def loopback_environment(env: MutableMapping[str, str] | None = None) -> list[str]:
    """Keep ROS discovery on this computer: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
    (whatever it was), no ``ROS_STATIC_PEERS``, and a random ``ROS_DOMAIN_ID`` in 1-100 unless
    one is set. Changes ``env`` (default ``os.environ``) and returns what it did."""
    env = os.environ if env is None else env
    notes = []
    was = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    if was != "LOCALHOST":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        if was:
            notes.append(f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (was {was}: the replay "
                         "stays on this computer)")
    if env.pop("ROS_STATIC_PEERS", None):
        notes.append("ROS_STATIC_PEERS ignored (the replay stays on this computer)")
    if not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
        notes.append(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (random)")
    return notes


def config_file(robot: str) -> Path:
    """``config/<robot>.yaml`` of the package (the colcon install's share directory, else
    the source tree beside this module)."""
    if robot not in ROBOTS:
        raise ReplayError(f"--robot: unknown model {robot!r}; known: {', '.join(ROBOTS)}")
    dirs = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import (
                PackageNotFoundError,
                get_package_share_directory,
            )

            try:
                dirs.append(Path(get_package_share_directory("comet_opt_ros")) / "config")
            except PackageNotFoundError:
                pass
        except ImportError:
            pass
    dirs.append(Path(__file__).resolve().parents[1] / "config")
    for d in dirs:
        if (d / f"{robot}.yaml").is_file():
            return d / f"{robot}.yaml"
    raise ReplayError(f"--robot: config/{robot}.yaml not found in {', '.join(map(str, dirs))}")


def _parse_param(item: str) -> tuple[str, Any]:
    import yaml

    name, sep, text = item.partition(":=")
    if not sep or not name.strip():
        raise ReplayError(f"--param: expected NAME:=VALUE, got {item!r}")
    try:
        return name.strip(), yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError as exc:
        raise ReplayError(f"--param {name}: not a YAML value ({exc})") from None


def node_parameters(params_file: Path, overrides: Sequence[str]
                    ) -> tuple[PlannerNodeSettings, dict[str, Any], list[str]]:
    """The node's settings from its parameter file and ``NAME:=VALUE`` overrides, validated
    as the node validates them, with ``use_sim_time`` and a ``pose_array`` people source (the
    replay's clock and people); returns the settings, the overrides to pass on and notes."""
    import yaml

    try:
        data = yaml.safe_load(params_file.read_text())
    except OSError as exc:
        raise ReplayError(f"--params: cannot read {params_file} ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ReplayError(f"--params: {params_file} is not YAML ({exc})") from None
    try:
        values = flatten_ros_yaml(data)
    except SettingsError as exc:
        raise ReplayError(f"--params: {params_file}: {exc}") from None
    extra = dict(_parse_param(item) for item in overrides)
    values.update(extra)
    notes = []
    if values.get("people_source", "pose_array") != "pose_array":
        notes.append(f"people_source: {values['people_source']} -> pose_array (the replay "
                     "feeds people as a PoseArray)")
    extra["people_source"] = values["people_source"] = "pose_array"
    extra["use_sim_time"] = values["use_sim_time"] = True
    try:
        settings = PlannerNodeSettings.from_parameters(values)
    except SettingsError as exc:
        raise ReplayError(f"node parameter {exc}") from None
    from comet_opt.planners import available_planners
    from comet_opt.solvers import available_solvers

    for name, known in (("planner", available_planners()), ("solver", available_solvers())):
        if getattr(settings, name) not in known:
            raise ReplayError(f"node parameter {name}: {getattr(settings, name)!r} is not "
                              f"available; available: {', '.join(known)}")
    return settings, extra, notes


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else (".inf" if value > 0 else "-.inf")
    return json.dumps(value) if not isinstance(value, str) else value


# -- outputs -----------------------------------------------------------------------------------
def _outputs(out: Path, overwrite: bool):
    """``--out`` written atomically (:class:`~comet_opt.core.files.AtomicDir`)."""
    from comet_opt.core.files import AtomicDir

    if out.exists() and not overwrite:
        raise ReplayError(f"--out: {out} exists (pass --overwrite to replace it)")
    if out.exists() and not out.is_dir():
        raise ReplayError(f"--out: {out} is not a directory")
    return AtomicDir(out)


_QOS = ("- history: 1\n  depth: 10\n  reliability: {reliability}\n  durability: 2\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false\n")


class _Recorder:
    """An MCAP file of the ``ros2`` profile written as messages come (CDR bytes as published
    or received, schemas from :func:`comet_opt.evaluation.ros2_schemas.schema_text`)."""

    def __init__(self, path: Path, topics: Mapping[str, str]) -> None:
        from mcap.writer import CompressionType, Writer
        from mcap_ros2 import __version__ as ros2_version

        from comet_opt.evaluation.ros2_schemas import schema_text

        self._fh = open(path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2",
                           library=f"comet-opt replay mcap-ros2-support/{ros2_version}")
        self._channels: dict[str, int] = {}
        self.counts: Counter[str] = Counter()
        schemas: dict[str, int] = {}
        for topic, datatype in topics.items():
            if datatype not in schemas:
                schemas[datatype] = self._writer.register_schema(
                    datatype, "ros2msg", schema_text(datatype).encode())
            reliability = 2 if topic == "/odom" else 1          # sensor data: best effort
            self._channels[topic] = self._writer.register_channel(
                topic, "cdr", schemas[datatype],
                {"offered_qos_profiles": _QOS.format(reliability=reliability)})

    def write(self, topic: str, t: float, data: bytes) -> None:
        ns = int(round(t * 1e9))
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                                 data=bytes(data), sequence=self.counts[topic])
        self.counts[topic] += 1

    def finish(self, metadata: Mapping[str, Mapping[str, str]]) -> None:
        for name, values in metadata.items():
            self._writer.add_metadata(name, dict(values))
        self._writer.finish()
        self._fh.close()


# -- the replay --------------------------------------------------------------------------------
def _ros_time(t: float):
    from builtin_interfaces.msg import Time

    ns = int(round(max(t, 0.0) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


@dataclass
class _Received:
    """What the node published, as received (replay clock, s)."""

    commands: list[tuple[float, float, float]] = field(default_factory=list)
    status: list[tuple[float, dict[str, str]]] = field(default_factory=list)
    logs: list[tuple[float, int, str]] = field(default_factory=list)
    markers: int = 0
    goal_taken: bool = False


class _Replay:
    """One replay (module docstring): the node's process, this process's ROS node, the loop."""

    def __init__(self, crowd: Crowd, settings: PlannerNodeSettings, node_cmd: list[str],
                 args, out: Path) -> None:
        self.crowd, self.s, self.node_cmd, self.args, self.out = crowd, settings, node_cmd, \
            args, out
        self.closed_loop = args.odom == "sim"
        self.shift = CLOCK_START - crowd.t_begin if crowd.t_begin < CLOCK_START else 0.0
        end = crowd.t_end
        if not self.closed_loop:
            end = min(end, float(crowd.odometry[-1, 0]))
        if args.duration is not None:
            end = min(end, crowd.t_begin + args.duration)
        self.t_end = end
        self.got = _Received()
        self.robot_path: list[tuple[float, float, float]] = []     # (recording t, x, y)
        self.stopping: list[int] = []
        self.t = crowd.t_begin
        self.recording = False          # the start-up messages are not recorded

    # replay clock <-> recording time
    def clock(self, t: float) -> float:
        return t + self.shift

    def run(self) -> dict[str, Any]:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        context = Context()
        # no ROS arguments of our own (sys.argv holds the replay's '-p NAME:=VALUE')
        rclpy.init(args=["comet_replay"], context=context,
                   domain_id=int(os.environ["ROS_DOMAIN_ID"]),
                   signal_handler_options=SignalHandlerOptions.NO)
        log = open(self.out / "node.log", "wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(self.node_cmd, stdout=log, stderr=subprocess.STDOUT,
                                     env=env)
        wall0 = time.monotonic()
        try:
            self.node = rclpy.create_node("comet_replay", context=context)
            self._setup_ros()
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.node)
            self._start()
            started = time.monotonic()
            self._loop()
            wall = time.monotonic() - started
            exit_s = self._stop_node()
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            log.close()
            rec = getattr(self, "recorder", None)
            if rec is not None:
                rec.finish({"rosbag2": {"ROS_DISTRO": "jazzy"},
                            "comet_opt_replay": {"source": self.crowd.source,
                                                 "odom": self.args.odom,
                                                 "speed": repr(self.args.speed)}})
            executor = getattr(self, "executor", None)
            if executor is not None:
                executor.shutdown(timeout_sec=0.0)
            node = getattr(self, "node", None)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
        return self._summary(wall, time.monotonic() - wall0, exit_s)

    def _setup_ros(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray, PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rcl_interfaces.msg import Log
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from visualization_msgs.msg import MarkerArray

        s, n = self.s, self.node
        self.clock_pub = n.create_publisher(Clock, "/clock", 10)
        self.odom_pub = n.create_publisher(Odometry, s.topics["odom_topic"],
                                           qos_profile_sensor_data)
        self.people_pub = n.create_publisher(PoseArray, s.topics["people_topic"], 10)
        self.goal_pub = n.create_publisher(PoseStamped, s.topics["goal_topic"], 10)
        self.cmd_class = TwistStamped if s.cmd_stamped else Twist
        self.cmd_sub = n.create_subscription(self.cmd_class, s.cmd_topic, self._on_cmd, 50,
                                             raw=True)
        self.marker_sub = n.create_subscription(MarkerArray, s.topics["markers_topic"],
                                                self._on_markers, 10, raw=True)
        self.status_sub = n.create_subscription(DiagnosticArray, s.topics["status_topic"],
                                                self._on_status, 50, raw=True)
        n.create_subscription(Log, "/rosout", self._on_log, 100)
        self.PoseStamped, self.DiagnosticArray = PoseStamped, DiagnosticArray
        self.topic = {"odom": self.odom_pub.topic_name, "people": self.people_pub.topic_name,
                      "goal": self.goal_pub.topic_name, "cmd": self.cmd_sub.topic_name,
                      "markers": self.marker_sub.topic_name,
                      "status": self.status_sub.topic_name}
        self.recorder = _Recorder(self.out / "replay.mcap", {
            self.topic["odom"]: _ODOM_TYPE, "/tf": "tf2_msgs/msg/TFMessage",
            self.topic["people"]: _PEOPLE_TYPE, self.topic["goal"]: _GOAL_TYPE,
            self.topic["cmd"]: _TWIST_TYPES[1 if s.cmd_stamped else 0],
            self.topic["markers"]: "visualization_msgs/msg/MarkerArray",
            self.topic["status"]: "diagnostic_msgs/msg/DiagnosticArray"})
        from mcap_ros2._dynamic import serialize_dynamic

        from comet_opt.evaluation.ros2_schemas import schema_text

        tf = "tf2_msgs/msg/TFMessage"
        self._encode_tf = serialize_dynamic(tf, schema_text(tf))[tf]

    # -- callbacks (the node's outputs) --
    def _on_cmd(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, self.cmd_class)
        tw = msg.twist if self.s.cmd_stamped else msg
        v, w = float(tw.linear.x), float(tw.angular.z)
        c = self.clock(self.t)
        self.got.commands.append((self.t, v, w))
        self.recorder.write(self.topic["cmd"], c, data)
        if self.closed_loop:
            self.base.v, self.base.omega = v, w

    def _on_markers(self, data: bytes) -> None:
        self.got.markers += 1
        self.recorder.write(self.topic["markers"], self.clock(self.t), data)

    def _on_status(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, self.DiagnosticArray)
        self.recorder.write(self.topic["status"], self.clock(self.t), data)
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            values["_message"] = st.message
            self.got.status.append((self.t, values))

    def _on_log(self, msg) -> None:
        if msg.name != NODE_NAME:
            return
        self.got.logs.append((self.t, int(msg.level), str(msg.msg)))
        if msg.msg.startswith("new goal"):
            self.got.goal_taken = True

    # -- what this process publishes --
    def _publish(self, pub, topic: str, msg, t: float) -> None:
        from rclpy.serialization import serialize_message

        data = serialize_message(msg)
        pub.publish(data)
        if self.recording:
            self.recorder.write(topic, self.clock(t), data)

    def _publish_clock(self) -> None:
        from rosgraph_msgs.msg import Clock

        self.clock_pub.publish(Clock(clock=_ros_time(self.clock(self.t))))

    def _publish_odom(self, t: float, x: float, y: float, heading: float, v: float,
                      omega: float, lag: float = 0.0) -> None:
        from .conversions import state_to_odometry

        stamp = self.clock(t - lag)
        msg = state_to_odometry(stamp, x, y, heading, v, omega, self.s.frame_id, "base_link")
        self._publish(self.odom_pub, self.topic["odom"], msg, t)
        if not self.recording:
            return
        q = {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * heading), "w": math.cos(0.5 * heading)}
        sec, nsec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
        self.recorder.write("/tf", self.clock(t), self._encode_tf({"transforms": [{
            "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": self.s.frame_id},
            "child_frame_id": "base_link",
            "transform": {"translation": {"x": x, "y": y, "z": 0.0}, "rotation": q}}]}))
        self.robot_path.append((t, x, y))

    def _publish_people(self, fr: PeopleFrame) -> None:
        from .conversions import pose_array_from_positions

        stamp = 0.0 if fr.lag is None else self.clock(fr.t - fr.lag)
        msg = pose_array_from_positions(stamp, fr.positions,
                                        np.stack([np.cos(fr.yaws), np.sin(fr.yaws)], axis=1),
                                        fr.frame_id or self.s.frame_id)
        self._publish(self.people_pub, self.topic["people"], msg, fr.t)

    def _publish_goal(self) -> None:
        from rclpy.serialization import serialize_message

        msg = self.PoseStamped()
        msg.header.stamp = _ros_time(self.clock(self.t))
        msg.header.frame_id = self.s.frame_id
        msg.pose.position.x, msg.pose.position.y = self.crowd.goal
        msg.pose.orientation.w = 1.0
        self._goal_data = serialize_message(msg)
        self.goal_pub.publish(self._goal_data)

    def _publish_robot(self) -> None:
        """Odometry at the current time: the simulated base, or the recorded messages due."""
        if self.closed_loop:
            b = self.base
            self._publish_odom(self.t, b.x, b.y, b.theta, b.v, b.omega)
            return
        odom = self.crowd.odometry
        while self._k_odom < len(odom) and odom[self._k_odom, 0] <= self.t + 1e-9:
            t, x, y, h, v, w, lag = odom[self._k_odom]
            self._publish_odom(t, x, y, h, v, w, lag)
            self._k_odom += 1

    def _publish_people_due(self) -> None:
        P = self.crowd.people
        while self._k_people < len(P) and P[self._k_people].t <= self.t + 1e-9:
            self._publish_people(P[self._k_people])
            self._k_people += 1

    def _publish_state(self) -> None:
        """The clock, then the latest odometry and people at the current time (again)."""
        self._publish_clock()
        times = [fr.t for fr in self.crowd.people]
        self._k_people = max(int(np.searchsorted(times, self.t + 1e-9)) - 1, 0)
        self._publish_people_due()
        if not self.closed_loop:
            odom = self.crowd.odometry[:, 0]
            self._k_odom = max(int(np.searchsorted(odom, self.t + 1e-9)) - 1, 0)
        self._publish_robot()

    # -- phases --
    def _spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=left)

    def _check_node(self) -> None:
        """Raise when the node has exited by itself (not after an interrupt, which reaches
        it too when it comes from the terminal) or the replay is interrupted during start."""
        if self.stopping:
            raise _Interrupted()
        if self.proc.poll() is not None:
            raise _NodeFailed(self.proc.returncode)

    def _start(self) -> None:
        """Wait for the node (its subscriptions and publishers), give it the first odometry
        and people, and send the goal until the node says it took it; the clock stands still
        meanwhile, so nothing is planned before the crowd starts."""
        from .fake_turtlebot import UnicycleBase

        x, y, h = self.crowd.start
        self.base = UnicycleBase(x, y, h)
        self._k_people = self._k_odom = 0
        deadline = time.monotonic() + self.args.startup_timeout
        n = self.node

        def ready() -> bool:
            return (self.clock_pub.get_subscription_count() > 0
                    and self.odom_pub.get_subscription_count() > 0
                    and self.people_pub.get_subscription_count() > 0
                    and self.goal_pub.get_subscription_count() > 0
                    and n.count_publishers(self.topic["cmd"]) > 0
                    and n.count_publishers(self.topic["status"]) > 0)

        while not ready():
            self._check_node()
            if time.monotonic() > deadline:
                raise _NodeFailed(None, f"the node did not come up within "
                                        f"{self.args.startup_timeout:g} s")
            self._spin_for(0.05)
        # Until the node has the goal: the clock and the state at the start every 0.1 s
        # (unrecorded), and the goal every 0.5 s once the state has gone out for 0.3 s. The
        # goal's subscription (reliable) can match before the odometry's (best effort, which
        # loses what comes before): a goal ahead of the odometry would stop the first tick.
        t_ready = time.monotonic()
        last_state = last_goal = -math.inf
        while not self.got.goal_taken:
            self._check_node()
            now = time.monotonic()
            if now > deadline:
                raise _NodeFailed(None, f"the node did not take the goal within "
                                        f"{self.args.startup_timeout:g} s")
            if now - last_state >= 0.1:
                self._publish_state()
                last_state = now
            if now - t_ready >= 0.3 and now - last_goal >= 0.5:
                self._publish_goal()
                last_goal = now
            self._spin_for(0.02)
        # the first recorded messages: the goal the node took and the state at the start
        self.recording = True
        self.recorder.write(self.topic["goal"], self.clock(self.t), self._goal_data)
        self._publish_state()
        self._spin_for(0.05)

    def _loop(self) -> None:
        """Advance the clock by ``1 / BASE_RATE`` per step, paced at ``--speed``; the base
        moves with the command it holds, then odometry and due people go out."""
        dt = 1.0 / BASE_RATE
        wall_dt = dt / self.args.speed
        next_wall = time.monotonic()
        reached_at = None
        while self.t < self.t_end - 1e-9 and not self.stopping:
            if self.proc.poll() is not None:
                if self.stopping:
                    break
                raise _NodeFailed(self.proc.returncode)
            step = min(dt, self.t_end - self.t)
            if self.closed_loop:
                self.base.step(step)
            self.t += step
            self._publish_clock()
            self._publish_robot()
            self._publish_people_due()
            next_wall += wall_dt
            if time.monotonic() - next_wall > 0.25:    # far behind: do not catch up in a burst
                next_wall = time.monotonic()
            self._spin_for(next_wall - time.monotonic())
            if reached_at is None and any(v.get("state") == "arrived"
                                          for _, v in self.got.status[-5:]):
                reached_at = self.t
            if reached_at is not None and self.t >= reached_at + AFTER_GOAL:
                break

    def _stop_node(self) -> float | None:
        """SIGINT to the node; keep receiving (its last zero) until it exits; wall seconds
        (None when it had exited already, or was killed)."""
        if self.proc.poll() is not None:
            self._spin_for(0.05)
            return None
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGINT)
        while self.proc.poll() is None and time.monotonic() - t0 < EXIT_WAIT:
            self.executor.spin_once(timeout_sec=0.01)
        took = time.monotonic() - t0
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
            self.killed = True
            return None
        self._spin_for(0.05)                           # a zero still in flight
        return took

    # -- the summary --
    def _summary(self, wall: float, total_wall: float, exit_s: float | None) -> dict[str, Any]:
        s, got = self.s, self.got
        t0 = self.crowd.t_begin
        cmds = np.array(got.commands, float).reshape(-1, 3) - [t0, 0.0, 0.0]
        limits = check_commands(cmds, s.profile, s.period, s.allow_reverse)
        robot = np.array(self.robot_path, float).reshape(-1, 3)
        _, keep = np.unique(robot[:, 0], return_index=True) if len(robot) else (None, [])
        approach = closest_approach(robot[np.sort(keep)] if len(robot) else robot,
                                    self.crowd.people, s.profile.radius + s.person_radius)
        if approach["at"] is not None:
            approach["at"] = round(approach["at"] - t0, 3)
        states = Counter(v.get("state", "") for _, v in got.status)
        modes = Counter(v["mode"] for _, v in got.status if v.get("state") == "driving"
                        and v.get("mode"))
        reasons: dict[str, dict[str, Any]] = {}
        for t, v in got.status:
            why = v.get("reason", "")
            if not why:
                continue
            key = re.sub(r"\d+(\.\d+)?", "#", why)
            r = reasons.setdefault(key, {"reason": why, "first_t": round(t - t0, 3),
                                         "count": 0})
            r["count"] += 1
        arrived = [t for t, v in got.status if v.get("state") == "arrived"]
        last = robot[-1, 1:] if len(robot) else np.array(self.crowd.start[:2])
        to_goal = float(np.hypot(*(np.asarray(self.crowd.goal) - last)))
        overruns = max((int(v.get("overruns", "0") or 0) for _, v in got.status), default=0)
        warnings = [m for _, level, m in got.logs if level >= 30]
        people_sizes = [len(fr.positions) for fr in self.crowd.people
                        if t0 <= fr.t <= self.t + 1e-9]
        out = {
            "source": self.crowd.source, "odom": self.args.odom,
            "node": {"planner": s.planner, "profile": s.profile.name, "rate": s.rate,
                     "cmd_topic": self.topic["cmd"],
                     "cmd_type": "TwistStamped" if s.cmd_stamped else "Twist",
                     "exit_after_sigint_s": None if exit_s is None else round(exit_s, 3),
                     "exit_status": self.proc.returncode,
                     "killed": bool(getattr(self, "killed", False))},
            "replayed_s": round(self.t - t0, 3), "speed": self.args.speed,
            "wall_s": round(wall, 3), "total_wall_s": round(total_wall, 3),
            "clock_offset_s": self.shift,
            "interrupted": bool(self.stopping),
            "commands": limits,
            "commands_while_driving": int(np.count_nonzero((cmds[:, 1] != 0) |
                                                          (cmds[:, 2] != 0))),
            "final_command_zero": bool(len(cmds) and cmds[-1, 1] == 0 and cmds[-1, 2] == 0),
            "people": {"messages": len(people_sizes),
                       "max_per_message": max(people_sizes, default=0), **approach},
            "states": dict(states), "modes": dict(modes),
            "stop_reasons": sorted(reasons.values(), key=lambda r: r["first_t"]),
            "overruns": overruns, "markers": got.markers,
            "warnings": len(warnings), "first_warnings": warnings[:3],
            "goal": {"position": list(self.crowd.goal), "reached": bool(arrived),
                     "reached_at_s": round(arrived[0] - t0, 3) if arrived else None,
                     "distance_left": round(to_goal, 3)},
            "recorded": dict(self.recorder.counts),
        }
        if not self.closed_loop and len(self.crowd.commands) and len(cmds):
            R = self.crowd.commands
            k = np.clip(np.searchsorted(R[:, 0], cmds[:, 0] + t0, side="right") - 1, 0,
                        len(R) - 1)
            out["versus_recorded"] = {
                "median_abs_dv": float(np.median(np.abs(cmds[:, 1] - R[k, 1]))),
                "median_abs_domega": float(np.median(np.abs(cmds[:, 2] - R[k, 2])))}
        return out


class _Interrupted(Exception):
    """SIGINT or SIGTERM before the replay started."""


class _NodeFailed(RuntimeError):
    def __init__(self, code: int | None, why: str = "") -> None:
        super().__init__(why or f"the node exited with status {code}")
        self.code = code


# -- entry points ------------------------------------------------------------------------------
def _node_command(params_file: Path, overrides: Mapping[str, Any]) -> list[str]:
    cmd = [sys.executable, "-m", "comet_opt_ros.planner_node", "--ros-args",
           "--params-file", str(params_file)]
    for name, value in overrides.items():
        cmd += ["-p", f"{name}:={_ros_value(value)}"]
    return cmd


def _print_summary(summary: Mapping[str, Any], out: Path) -> None:
    c, p, g, n = summary["commands"], summary["people"], summary["goal"], summary["node"]
    print(f"replay: {c['count']} commands from {NODE_NAME} ({n['planner']} on {n['profile']}, "
          f"{n['cmd_topic']} {n['cmd_type']}) over {summary['replayed_s']:.1f} s of "
          f"{summary['source']} ({summary['odom']} odometry, {summary['speed']:g}x, "
          f"{summary['wall_s']:.1f} s wall)")
    if c["count"]:
        lim = c["limits"]
        verdict = "within the limits" if c["within_limits"] else \
            f"{c['violations']} OUTSIDE the limits, first: {c['first_violations'][0]}"
        print(f"limits: {verdict} (v {c['min_v']:.2f}..{c['max_v']:.2f} of "
              f"{lim['min_v']:g}..{lim['max_v']:g} m/s, |omega| {c['max_abs_omega']:.2f} of "
              f"{lim['max_omega']:g} rad/s, steps {c['max_dv']:.3f} of {lim['max_dv']:.3f} m/s "
              f"and {c['max_domega']:.3f} of {lim['max_domega']:.3f} rad/s)")
    if p["min_distance"] is not None:
        print(f"people: {p['messages']} messages, up to {p['max_per_message']} people; "
              f"closest {p['min_distance']:.2f} m at t = {p['at']:.1f} s "
              f"(contact below {p['contact']:.2f} m: {p['contact_frames']} messages)")
    modes = ", ".join(f"{k} {v}" for k, v in sorted(summary["modes"].items())) or "none"
    states = ", ".join(f"{k} {v}" for k, v in sorted(summary["states"].items())) or "none"
    print(f"modes: {modes}; states: {states}; overruns: {summary['overruns']}")
    stops = "; ".join(f"{r['reason']} (x{r['count']}, from t = {r['first_t']:.1f} s)"
                      for r in summary["stop_reasons"]) or "none"
    print(f"stops: {stops}")
    print("goal: " + (f"reached at t = {g['reached_at_s']:.1f} s" if g["reached"] else
                      f"not reached ({g['distance_left']:.2f} m left)"))
    exit_s = n["exit_after_sigint_s"]
    print(f"node: exit status {n['exit_status']}"
          + (f", {exit_s:.2f} s after SIGINT" if exit_s is not None else "")
          + (", killed" if n["killed"] else ""))
    rec = ", ".join(f"{k} {v}" for k, v in sorted(summary["recorded"].items()))
    print(f"output: {out / 'replay.mcap'} ({rec}), {out / 'summary.json'}, {out / 'node.log'}")


def run(argv: Sequence[str] | None = None) -> int:
    """The replay's command line (``comet_opt.commands.replay_node``); returns the exit
    status: 0 ran and every command within the limits, 1 a command outside them or the node
    failed, 2 bad input, 130 interrupted."""
    import argparse

    parser = argparse.ArgumentParser(prog="comet_replay", description=(
        "Feed a recorded crowd to the comet_planner node on loopback and record its commands."))
    add_arguments(parser)
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    prog = args.prog or parser.prog
    try:
        return _run(args, prog)
    except ReplayError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2


def _run(args, prog: str) -> int:
    from comet_opt.core.errors import UsageError

    try:
        check_source(args)
    except UsageError as exc:
        raise ReplayError(str(exc)) from None
    import importlib.util

    for module, extra in (("rclpy", "ros"), ("mcap_ros2", "mcap"), ("yaml", "yaml")):
        if importlib.util.find_spec(module) is None:
            raise ReplayError(f"needs {module}: pip install 'comet-opt[{extra}]'")
    params_file = Path(args.params) if args.params else config_file(args.robot or "turtlebot4")
    settings, overrides, notes = node_parameters(params_file, args.param)
    if args.recording is not None:
        crowd = crowd_from_recording(args.recording, args.people_topic, args.odom_topic,
                                     args.goal, args.start, args.odom == "recorded",
                                     settings.frame_id)
    else:
        from comet_opt.commands.replay_node import data_dir

        crowd = crowd_from_sequence(args.sequence, args.seed, data_dir(args),
                                    args.people_rate, args.duration, args.goal, args.start)
    outputs = _outputs(Path(args.out), args.overwrite)
    notes += loopback_environment()
    for note in notes:
        print(f"{prog}: {note}")
    replay = _Replay(crowd, settings, _node_command(params_file, overrides), args, outputs.tmp)

    def request_stop(signum, _frame) -> None:
        replay.stopping.append(signum)

    old = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            summary = replay.run()
        except _Interrupted:
            print(f"{prog}: interrupted before the replay started", file=sys.stderr)
            outputs.discard()
            return 130
        except _NodeFailed as exc:
            tail = (outputs.tmp / "node.log").read_text(errors="replace").strip().splitlines()
            said = next((ln for ln in reversed(tail) if "invalid parameter" in ln), None)
            if said is not None and exc.code == 2:
                raise ReplayError(f"the node refused its parameters: {said}") from None
            print(f"{prog}: failed: {exc}; the node's last output:", file=sys.stderr)
            for line in tail[-8:]:
                print(f"  {line}", file=sys.stderr)
            outputs.discard()
            return 1
        summary["environment"] = {"ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"],
                                  "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        summary["notes"] = notes
        (outputs.tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        outputs.commit()
    except BaseException:
        outputs.discard()
        raise
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    _print_summary(summary, outputs.out)
    if summary["interrupted"]:
        return 130
    ok = summary["commands"]["within_limits"] and summary["node"]["exit_status"] == 0 \
        and summary["commands"]["count"] > 0
    return 0 if ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``comet_replay`` (``ros2 run comet_opt_ros comet_replay``)."""
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
