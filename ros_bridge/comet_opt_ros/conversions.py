"""Pure conversions between ROS 2 messages and comet-opt types (no node, no graph).

Frames and units follow SPEC §1: the world frame is the odometry frame, x/y on the ground, yaw
counter-clockwise positive and wrapped to (-pi, pi]; SI units. A unicycle's command is the
forward speed ``v = twist.linear.x`` (m/s) and the yaw rate ``omega = twist.angular.z``
(rad/s); every other twist component is zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseArray,
    PoseStamped,
    Quaternion,
    Twist,
    TwistStamped,
    Vector3,
)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from comet_opt.core.problem import wrap_angle
from comet_opt.markers import LEVEL_COLOURS, MarkerSpec, marker_messages, ros_time
from comet_opt.markers import scene_markers as build_scene_markers

__all__ = [
    "OdometryState", "time_to_seconds", "seconds_to_time", "yaw_from_quaternion",
    "quaternion_from_yaw", "odometry_to_state", "state_to_odometry", "goal_from_pose",
    "positions_from_pose_array", "pose_array_from_cdr", "pose_array_from_positions",
    "make_twist", "twist_values",
    "LEVEL_COLOURS", "marker_array", "scene_markers", "status_array", "image_to_array",
    "depth_to_metres", "intrinsics_from_camera_info",
]


# -- time --------------------------------------------------------------------------------------
def time_to_seconds(stamp: Time) -> float:
    """``builtin_interfaces/Time`` to seconds (float)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def seconds_to_time(t: float) -> Time:
    """Seconds (>= 0) to ``builtin_interfaces/Time``; rounds to the nanosecond."""
    return Time(**ros_time(t))


# -- orientation -------------------------------------------------------------------------------
def yaw_from_quaternion(q: Quaternion) -> float:
    """Yaw (rad, in (-pi, pi]) of a quaternion, ZYX convention (REP 103).

    ``yaw = atan2(2 (w z + x y), w^2 + x^2 - y^2 - z^2)``, which equals the unit-quaternion form
    ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))`` and does not need normalisation. A zero or
    non-finite quaternion raises ValueError.
    """
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = x * x + y * y + z * z + w * w
    if not math.isfinite(n) or n == 0.0:
        raise ValueError("orientation: quaternion must be finite and non-zero")
    return wrap_angle(math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """The unit quaternion of a rotation by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


# -- odometry ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class OdometryState:
    """The robot as odometry reports it (world = odometry frame, SPEC §1).

    Attributes
    ----------
    stamp : float
        Header time (s).
    position : ndarray (2,)
        ``(x, y)`` (m).
    heading : float
        Yaw (rad).
    v : float
        Forward speed in the body frame, ``twist.linear.x`` (m/s).
    omega : float
        Yaw rate, ``twist.angular.z`` (rad/s).
    frame_id : str
        The odometry frame.
    """

    stamp: float
    position: np.ndarray
    heading: float
    v: float
    omega: float
    frame_id: str = "odom"

    @property
    def velocity(self) -> np.ndarray:
        """Ground velocity in the world frame, ``v (cos heading, sin heading)``."""
        return self.v * np.array([math.cos(self.heading), math.sin(self.heading)])


def odometry_to_state(msg: Odometry) -> OdometryState:
    """``nav_msgs/Odometry`` to :class:`OdometryState`; non-finite values raise ValueError.

    REP 105: the pose is in ``header.frame_id`` (odom), the twist in ``child_frame_id``
    (base_link), so ``twist.linear.x`` is the forward speed.
    """
    p = msg.pose.pose.position
    pos = np.array([p.x, p.y], dtype=float)
    v = float(msg.twist.twist.linear.x)
    omega = float(msg.twist.twist.angular.z)
    if not (np.all(np.isfinite(pos)) and math.isfinite(v) and math.isfinite(omega)):
        raise ValueError("odometry: position and twist must be finite")
    heading = yaw_from_quaternion(msg.pose.pose.orientation)
    pos.setflags(write=False)
    return OdometryState(time_to_seconds(msg.header.stamp), pos, heading, v, omega,
                         msg.header.frame_id or "odom")


def state_to_odometry(stamp: float, x: float, y: float, heading: float, v: float,
                      omega: float, frame_id: str = "odom",
                      child_frame_id: str = "base_link") -> Odometry:
    """A unicycle's state as ``nav_msgs/Odometry`` (the fake TurtleBot's output)."""
    msg = Odometry()
    msg.header.stamp = seconds_to_time(stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position = Point(x=float(x), y=float(y), z=0.0)
    msg.pose.pose.orientation = quaternion_from_yaw(heading)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)
    return msg


def goal_from_pose(msg: PoseStamped) -> np.ndarray:
    """The goal position ``g`` (m) of a ``geometry_msgs/PoseStamped`` (orientation unused)."""
    g = np.array([msg.pose.position.x, msg.pose.position.y], dtype=float)
    if not np.all(np.isfinite(g)):
        raise ValueError("goal_pose: position must be finite")
    g.setflags(write=False)
    return g


# -- people ------------------------------------------------------------------------------------
def positions_from_pose_array(msg: PoseArray) -> np.ndarray:
    """Ground positions ``(n, 2)`` of a ``PoseArray`` of people; non-finite poses are dropped.

    Only ``position.x`` and ``position.y`` are read: identities and walking vectors come from
    :class:`comet_opt_ros.tracking.PoseArrayTracker` (see ``docs/ros.md``).
    """
    pts = np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)
    return pts[np.all(np.isfinite(pts), axis=1)]


def pose_array_from_cdr(data: bytes) -> tuple[float, str, np.ndarray]:
    """``(stamp, frame_id, positions (n, 2))`` of a *serialized* ``geometry_msgs/PoseArray``.

    Reads the CDR bytes (a subscription with ``raw=True``) with numpy, without building a
    Python object per pose: a 10,000-pose message costs about a millisecond instead of the
    ~150 ms of rclpy's deserialisation, during which no other callback of the node could run.
    Plain CDR (XCDR1) in either byte order is read directly; any other encapsulation goes
    through rclpy's deserialiser. Raises ValueError on a truncated or malformed message.
    Positions are not filtered (non-finite ones are kept for the caller to drop).
    """
    buf = memoryview(data)
    if len(buf) < 4:
        raise ValueError("people: message shorter than its CDR header")
    kind = bytes(buf[:2])
    if kind not in (b"\x00\x00", b"\x00\x01"):
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(bytes(data), PoseArray)
        return (time_to_seconds(msg.header.stamp), msg.header.frame_id,
                np.array([[p.position.x, p.position.y] for p in msg.poses],
                         dtype=float).reshape(-1, 2))
    end = "<" if kind == b"\x00\x01" else ">"
    body = buf[4:]

    def u32(off: int) -> int:
        if off + 4 > len(body):
            raise ValueError("people: truncated PoseArray message")
        return int(np.frombuffer(body, dtype=end + "u4", count=1, offset=off)[0])

    n_frame = u32(8)                                   # also checks the stamp's 8 bytes
    sec = int(np.frombuffer(body, dtype=end + "i4", count=1, offset=0)[0])
    nanosec = u32(4)
    if 12 + n_frame > len(body):
        raise ValueError("people: truncated PoseArray message (frame_id)")
    frame_id = bytes(body[12:12 + n_frame]).rstrip(b"\x00").decode("utf-8", "replace")
    off = 12 + n_frame
    off += (-off) % 4
    count = u32(off)
    if count == 0:
        return sec + 1e-9 * nanosec, frame_id, np.zeros((0, 2))
    off += 4
    off += (-off) % 8
    if off + 56 * count > len(body):
        raise ValueError(f"people: truncated PoseArray message ({count} poses announced)")
    poses = np.frombuffer(body, dtype=end + "f8", count=7 * count, offset=off).reshape(count, 7)
    return sec + 1e-9 * nanosec, frame_id, poses[:, :2].astype(float)


def pose_array_from_positions(stamp: float, positions: np.ndarray,
                              velocities: np.ndarray | None = None,
                              frame_id: str = "odom") -> PoseArray:
    """People as a ``PoseArray``; each pose's yaw is the walking direction when given."""
    msg = PoseArray()
    msg.header.stamp = seconds_to_time(stamp)
    msg.header.frame_id = frame_id
    P = np.asarray(positions, float).reshape(-1, 2)
    V = None if velocities is None else np.asarray(velocities, float).reshape(-1, 2)
    for k, (x, y) in enumerate(P):
        pose = Pose()
        pose.position = Point(x=float(x), y=float(y), z=0.0)
        yaw = 0.0 if V is None else math.atan2(V[k, 1], V[k, 0])
        pose.orientation = quaternion_from_yaw(yaw)
        msg.poses.append(pose)
    return msg


# -- commands ----------------------------------------------------------------------------------
def make_twist(v: float, omega: float, stamped: bool, stamp: float = 0.0,
               frame_id: str = "base_link") -> Twist | TwistStamped:
    """A unicycle command as ``Twist`` or ``TwistStamped``; non-finite input raises."""
    v, omega = float(v), float(omega)
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise ValueError(f"command: v and omega must be finite, got ({v}, {omega})")
    twist = Twist()
    twist.linear.x = v
    twist.angular.z = omega
    if not stamped:
        return twist
    msg = TwistStamped()
    msg.header.stamp = seconds_to_time(stamp)
    msg.header.frame_id = frame_id
    msg.twist = twist
    return msg


def twist_values(msg: Twist | TwistStamped) -> tuple[float, float]:
    """``(v, omega)`` of a ``Twist`` or ``TwistStamped``."""
    t = msg.twist if isinstance(msg, TwistStamped) else msg
    return float(t.linear.x), float(t.angular.z)


# -- visualisation -----------------------------------------------------------------------------
def marker_array(specs: Sequence[MarkerSpec], frame_id: str, stamp: float,
                 lifetime: float = 0.5) -> MarkerArray:
    """The markers of :func:`comet_opt.markers.marker_messages` (the one builder and field
    mapping the MCAP recorder uses too) as an rclpy ``visualization_msgs/MarkerArray``."""
    out = MarkerArray()
    for f in marker_messages(specs, frame_id, stamp, lifetime):
        m = Marker()
        m.header.frame_id = f["header"]["frame_id"]
        m.header.stamp = Time(**f["header"]["stamp"])
        m.action = f["action"]
        if f["action"] == Marker.ADD:
            m.ns, m.id, m.type = f["ns"], f["id"], f["type"]
            m.pose.orientation.w = 1.0
            m.scale = Vector3(**f["scale"])
            m.color = ColorRGBA(**f["color"])
            m.lifetime = Duration(**f["lifetime"])
            m.points = [Point(**p) for p in f["points"]]
        out.markers.append(m)
    return out


def scene_markers(scene, trajectory: np.ndarray | None, frame_id: str, stamp: float,
                  lifetime: float = 0.5, method: str = "comet") -> MarkerArray:
    """RViz markers for one planning step: :func:`comet_opt.markers.scene_markers` (groups by
    cohesion level, zones, the chosen deviation, the path) as a ``MarkerArray``.

    ``scene`` is the :class:`~comet_opt.method.scene.ScenePlan` the planner acted on (or
    None); the first marker is a ``DELETEALL`` so that groups that disappeared are removed.
    """
    return marker_array(build_scene_markers(scene, trajectory, method), frame_id, stamp,
                        lifetime)


# -- status ------------------------------------------------------------------------------------
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
           "error": DiagnosticStatus.ERROR, "stale": DiagnosticStatus.STALE}


def status_array(stamp: float, name: str, level: str, message: str,
                 values: Mapping[str, object], hardware_id: str = "") -> DiagnosticArray:
    """One ``DiagnosticStatus`` in a ``DiagnosticArray`` (the ``/diagnostics`` convention).

    ``level`` is ``ok``, ``warn``, ``error`` or ``stale``; ``values`` become key/value pairs
    (floats printed with 6 significant digits, ``None`` as an empty string).
    """
    if level not in _LEVELS:
        raise ValueError(f"level: must be one of {sorted(_LEVELS)}, got {level!r}")
    st = DiagnosticStatus()
    st.level = _LEVELS[level]
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    for key, val in values.items():
        if val is None:
            text = ""
        elif isinstance(val, float):
            text = f"{val:.6g}"
        else:
            text = str(val)
        st.values.append(KeyValue(key=str(key), value=text))
    arr = DiagnosticArray()
    arr.header.stamp = seconds_to_time(stamp)
    arr.status.append(st)
    return arr


# -- camera ------------------------------------------------------------------------------------
_ENCODINGS = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4),
    "bgra8": (np.uint8, 4), "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1),
    "mono16": (np.uint16, 1), "16UC1": (np.uint16, 1), "32FC1": (np.float32, 1),
}


def image_to_array(msg: Image) -> np.ndarray:
    """A ``sensor_msgs/Image`` as a numpy array ``(h, w)`` or ``(h, w, c)`` (no cv_bridge).

    Supports rgb8, bgr8, rgba8, bgra8, mono8/8UC1, mono16/16UC1 and 32FC1, honours ``step``
    (row padding) and ``is_bigendian``. Colour images keep their channel order.
    """
    if msg.encoding not in _ENCODINGS:
        raise ValueError(f"image.encoding: unsupported {msg.encoding!r}; "
                         f"supported: {', '.join(_ENCODINGS)}")
    dtype, channels = _ENCODINGS[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w = int(msg.height), int(msg.width)
    row = w * channels * dt.itemsize
    if msg.step < row or len(msg.data) < msg.step * h:
        raise ValueError(f"image.step: {msg.step} bytes per row and {len(msg.data)} bytes of "
                         f"data do not hold {h} rows of {row} bytes")
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(h, msg.step)[:, :row]
    arr = np.ascontiguousarray(buf).view(dt).reshape(h, w, channels)
    arr = arr.astype(dtype, copy=False)
    return arr[:, :, 0] if channels == 1 else arr


def depth_to_metres(msg: Image) -> np.ndarray:
    """A depth image in metres (float32): 16UC1 is millimetres (REP 118), 32FC1 metres.

    Holes (0 in 16UC1, 0 or NaN in 32FC1) become 0.
    """
    arr = image_to_array(msg)
    if msg.encoding in ("16UC1", "mono16"):
        return arr.astype(np.float32) * np.float32(1e-3)
    if msg.encoding == "32FC1":
        out = arr.astype(np.float32, copy=True)
        out[~np.isfinite(out)] = 0.0
        return out
    raise ValueError(f"depth.encoding: expected 16UC1 or 32FC1, got {msg.encoding!r}")


def intrinsics_from_camera_info(msg: CameraInfo) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` from ``CameraInfo.k`` (row-major 3x3 K)."""
    k = list(msg.k)
    fx, fy, cx, cy = float(k[0]), float(k[4]), float(k[2]), float(k[5])
    if not (fx > 0 and fy > 0):
        raise ValueError(f"camera_info.k: focal lengths must be > 0, got fx={fx}, fy={fy}")
    return fx, fy, cx, cy
