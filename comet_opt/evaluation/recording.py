"""Simulated trials as MCAP recordings with the standard ROS 2 schemas (extra ``[mcap]``).

A recording holds, in the odometry frame ``odom`` and stamped with simulation time (s from the
trial's start; log and publish times equal the stamps):

============== ================================= ==============================================
topic          type                              messages
============== ================================= ==============================================
/odom          nav_msgs/msg/Odometry             one per sample (pose, forward speed, yaw rate)
/tf            tf2_msgs/msg/TFMessage            one per sample (odom -> base_link)
/people        geometry_msgs/msg/PoseArray       one per sample (people present; yaw = walking
                                                 direction, as ``fake_crowd`` publishes them)
/cmd_vel       geometry_msgs/msg/Twist           one per control step (the planner's command)
/comet/markers visualization_msgs/msg/MarkerArray one per control step (:mod:`comet_opt.markers`
                                                 on the plan that drove the command)
/goal_pose     geometry_msgs/msg/PoseStamped     one, at the start
============== ================================= ==============================================

A trial of ``T`` samples has ``T - 1`` control steps. The file follows the MCAP ``ros2``
profile (schema encoding ``ros2msg``, message encoding ``cdr``, each channel's
``offered_qos_profiles``, a ``rosbag2`` metadata record naming the distribution), so
``ros2 bag play`` (with ``rosbag2_storage_mcap``) and Foxglove open it. Playing it on a live
robot's graph publishes ``/cmd_vel``: exclude that topic there (``--topics`` / ``--exclude``).

:class:`StepRecorder` is the simulator's ``record`` hook (it keeps each step's marker
description, only when a recording is asked for); :func:`write_recording` writes the file;
:func:`read_recording` reads one back (used by tests and by the node replay).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from comet_opt.markers import MarkerSpec, command_arc, marker_messages, ros_time, scene_markers

from .ros2_schemas import schema_text

__all__ = ["TOPICS", "StepRecorder", "write_recording", "read_recording", "Recording",
           "require_mcap", "ROS_DISTRO"]

ROS_DISTRO = "jazzy"
#: Topic -> ROS 2 type of a recording.
TOPICS: Mapping[str, str] = MappingProxyType({
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/people": "geometry_msgs/msg/PoseArray",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/comet/markers": "visualization_msgs/msg/MarkerArray",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
})

# QoS each channel was "offered" with (rosbag2's YAML; integer enums, which rosbag2 reads for
# a bare .mcap file): reliable, volatile, keep last 10; /tf keeps the last 100.
_QOS = ("- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: 2\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false\n")


def require_mcap(what: str = "--mcap") -> None:
    """Raise ImportError naming the extra when the MCAP writer is not installed."""
    try:
        import mcap  # noqa: F401
        import mcap_ros2  # noqa: F401
    except ImportError:
        raise ImportError(f"{what}: needs the MCAP writer: pip install 'comet-opt[mcap]'") \
            from None


@dataclass
class StepRecorder:
    """``run_trial``'s ``record`` hook: the marker description of every control step.

    Called as ``recorder(step, observation, command, planner)`` after the planner's step; it
    draws ``planner.scene`` (the plan that drove the command, never recomputed) and the arc of
    the command, with :func:`comet_opt.markers.scene_markers`.
    """

    markers: list[list[MarkerSpec]] = field(default_factory=list)

    def __call__(self, step: int, observation, command, planner) -> None:
        scene = getattr(planner, "scene", None)
        method = getattr(planner, "method", "comet")
        method = method if method in ("comet", "frozone") else "comet"
        arc = command_arc(float(observation.position[0]), float(observation.position[1]),
                          float(observation.heading), float(command.v), float(command.omega))
        walls = observation.walls if len(observation.walls) else None
        self.markers.append(scene_markers(scene, arc, method, walls))

    def write(self, trajectory, path: str | os.PathLike) -> Path:
        """:func:`write_recording` of ``trajectory`` with these markers."""
        return write_recording(trajectory, path, self.markers)


def _quaternion(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)}


def _header(t: float, frame_id: str) -> dict[str, Any]:
    return {"stamp": ros_time(t), "frame_id": frame_id}


def _messages(tr, markers, frame_id: str, child_frame_id: str):
    """``(topic, t, message dict)`` in time order (goal first)."""
    t0 = float(tr.t[0])
    goal = np.asarray(tr.scenario.goal, float)
    yield "/goal_pose", t0, {"header": _header(t0, frame_id), "pose": {
        "position": {"x": float(goal[0]), "y": float(goal[1]), "z": 0.0},
        "orientation": _quaternion(0.0)}}
    steps = len(tr.command)
    for k in range(len(tr.t)):
        t = float(tr.t[k])
        x, y = (float(c) for c in tr.position[k])
        h = float(tr.heading[k])
        pose = {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quaternion(h)}
        yield "/odom", t, {
            "header": _header(t, frame_id), "child_frame_id": child_frame_id,
            "pose": {"pose": pose, "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": {"x": float(tr.v[k]), "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": float(tr.w[k])}},
                      "covariance": [0.0] * 36}}
        yield "/tf", t, {"transforms": [{
            "header": _header(t, frame_id), "child_frame_id": child_frame_id,
            "transform": {"translation": {"x": x, "y": y, "z": 0.0},
                          "rotation": _quaternion(h)}}]}
        P, V = tr.people_position[k], tr.people_velocity[k]
        present = np.all(np.isfinite(P), axis=1)
        poses = []
        for p, v in zip(P[present], V[present], strict=True):
            yaw = math.atan2(v[1], v[0]) if np.all(np.isfinite(v)) else 0.0
            poses.append({"position": {"x": float(p[0]), "y": float(p[1]), "z": 0.0},
                          "orientation": _quaternion(yaw)})
        yield "/people", t, {"header": _header(t, frame_id), "poses": poses}
        if k < steps:
            v, w = (float(c) for c in tr.command[k])
            v, w = (v if math.isfinite(v) else 0.0), (w if math.isfinite(w) else 0.0)
            yield "/cmd_vel", t, {"linear": {"x": v, "y": 0.0, "z": 0.0},
                                  "angular": {"x": 0.0, "y": 0.0, "z": w}}
            specs = markers[k] if markers is not None else []
            # markers live until the next step's replace them (one control period)
            yield "/comet/markers", t, {"markers": marker_messages(specs, frame_id, t,
                                                                   lifetime=2.0 * tr.dt)}


def write_recording(trajectory, path: str | os.PathLike,
                    markers: list[list[MarkerSpec]] | None = None, frame_id: str = "odom",
                    child_frame_id: str = "base_link") -> Path:
    """Write one trial as an MCAP file (module docstring); returns the path.

    ``markers`` holds one list of :class:`~comet_opt.markers.MarkerSpec` per control step
    (:class:`StepRecorder`); without it ``/comet/markers`` carries only the clearing marker.
    The file is written to a temporary name and renamed, so it is never half-written.
    """
    require_mcap()
    from mcap.writer import CompressionType, Writer
    from mcap_ros2._dynamic import serialize_dynamic

    if markers is not None and len(markers) != len(trajectory.command):
        raise ValueError(f"markers: expected one list per control step "
                         f"({len(trajectory.command)}), got {len(markers)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            writer = Writer(fh, compression=CompressionType.ZSTD)
            from mcap_ros2 import __version__ as ros2_version

            writer.start(profile="ros2", library=f"comet-opt mcap-ros2-support/{ros2_version}")
            channels: dict[str, tuple[int, Any]] = {}
            for topic, datatype in TOPICS.items():
                text = schema_text(datatype)
                schema_id = writer.register_schema(datatype, "ros2msg", text.encode())
                encode = serialize_dynamic(datatype, text)[datatype]
                depth = 100 if topic == "/tf" else 10
                cid = writer.register_channel(topic, "cdr", schema_id, {
                    "offered_qos_profiles": _QOS.format(depth=depth)})
                channels[topic] = (cid, encode)
            seq: dict[str, int] = dict.fromkeys(TOPICS, 0)
            for topic, t, msg in _messages(trajectory, markers, frame_id, child_frame_id):
                cid, encode = channels[topic]
                ns = int(round(t * 1e9))
                writer.add_message(cid, log_time=ns, publish_time=ns, data=encode(msg),
                                   sequence=seq[topic])
                seq[topic] += 1
            writer.add_metadata("rosbag2", {"ROS_DISTRO": ROS_DISTRO})
            writer.add_metadata("comet_opt", {
                "planner": str(trajectory.planner), "scenario": str(trajectory.scenario.name),
                "dt": repr(float(trajectory.dt))})
            writer.finish()
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


@dataclass
class Recording:
    """A recording read back: per topic, the ``(log time in s, decoded message)`` pairs and
    the schema name; ``metadata`` maps metadata record names to their dicts."""

    messages: dict[str, list[tuple[float, Any]]]
    schemas: dict[str, str]
    metadata: dict[str, dict[str, str]]

    def count(self, topic: str) -> int:
        return len(self.messages.get(topic, ()))


def read_recording(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Recording:
    """Read an MCAP file of the ``ros2`` profile with the mcap reader and its ROS 2 decoder.

    Raises
    ------
    ValueError
        When the file is not a readable MCAP recording (naming the file).
    """
    require_mcap("recording")
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    wanted = None if topics is None else list(topics)
    messages: dict[str, list[tuple[float, Any]]] = {}
    schemas: dict[str, str] = {}
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=wanted, log_time_order=True):
                messages.setdefault(channel.topic, []).append(
                    (message.log_time * 1e-9, decoded))
                schemas[channel.topic] = schema.name if schema is not None else ""
            fh.seek(0)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except (McapError, EOFError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable MCAP recording ({exc})") from None
    return Recording(messages, schemas, metadata)
