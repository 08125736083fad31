"""comet_opt_ros.conversions: messages <-> comet-opt types, raw PoseArray bytes, markers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import Marker

from comet_opt.core.params import CometParams
from comet_opt.core.types import Person, RobotState
from comet_opt.method.scene import plan
from comet_opt_ros import conversions as cv
from comet_opt_ros.rgbd import bgr_from_image, frame_from_messages

ROS_DIR = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROS_DIR / "config").glob("*.yaml"))


# -- conversions -------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi, -3.0, 2.9])
def test_yaw_round_trip(yaw):
    q = cv.quaternion_from_yaw(yaw)
    assert math.isclose(math.cos(cv.yaw_from_quaternion(q) - yaw), 1.0, abs_tol=1e-12)


def test_yaw_of_unnormalised_quaternion_and_zero_quaternion():
    q = cv.quaternion_from_yaw(0.7)
    big = Quaternion(x=0.0, y=0.0, z=3 * q.z, w=3 * q.w)
    assert cv.yaw_from_quaternion(big) == pytest.approx(0.7)
    with pytest.raises(ValueError, match="orientation"):
        cv.yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))


def test_odometry_round_trip_and_world_velocity():
    msg = cv.state_to_odometry(12.25, 1.5, -2.0, 0.5, 0.3, -0.2)
    st = cv.odometry_to_state(msg)
    assert st.stamp == pytest.approx(12.25)
    np.testing.assert_allclose(st.position, [1.5, -2.0])
    assert st.heading == pytest.approx(0.5)
    assert (st.v, st.omega) == pytest.approx((0.3, -0.2))
    np.testing.assert_allclose(st.velocity, 0.3 * np.array([math.cos(0.5), math.sin(0.5)]))
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"


def test_odometry_with_nan_is_rejected():
    msg = cv.state_to_odometry(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    msg.twist.twist.linear.x = float("nan")
    with pytest.raises(ValueError, match="odometry"):
        cv.odometry_to_state(msg)


def test_time_conversions():
    t = cv.seconds_to_time(3.000000001)
    assert (t.sec, t.nanosec) == (3, 1)
    assert cv.time_to_seconds(t) == pytest.approx(3.000000001)
    with pytest.raises(ValueError):
        cv.seconds_to_time(-1.0)


@pytest.mark.parametrize("stamped", [False, True])
def test_make_twist_both_types(stamped):
    msg = cv.make_twist(0.25, -0.5, stamped, stamp=2.5, frame_id="base_link")
    assert isinstance(msg, TwistStamped if stamped else Twist)
    assert cv.twist_values(msg) == (0.25, -0.5)
    t = msg.twist if stamped else msg
    assert (t.linear.y, t.linear.z, t.angular.x, t.angular.y) == (0.0, 0.0, 0.0, 0.0)
    if stamped:
        assert cv.time_to_seconds(msg.header.stamp) == 2.5
        assert msg.header.frame_id == "base_link"


def test_make_twist_never_carries_nan():
    with pytest.raises(ValueError, match="finite"):
        cv.make_twist(float("nan"), 0.0, True)


def test_goal_and_pose_array():
    g = PoseStamped()
    g.pose.position.x, g.pose.position.y = 4.0, -1.0
    np.testing.assert_allclose(cv.goal_from_pose(g), [4.0, -1.0])
    P = np.array([[1.0, 2.0], [3.0, -1.0]])
    msg = cv.pose_array_from_positions(1.0, P, np.array([[0.0, 1.0], [-1.0, 0.0]]))
    np.testing.assert_allclose(cv.positions_from_pose_array(msg), P)
    assert cv.yaw_from_quaternion(msg.poses[0].orientation) == pytest.approx(math.pi / 2)
    msg.poses[1].position.x = float("inf")
    np.testing.assert_allclose(cv.positions_from_pose_array(msg), P[:1])


def test_scene_markers_colour_groups_by_level_and_draw_zones():
    robot = RobotState([0, 0], 0.0, [0.46, 0], [7, 0])
    people = [Person(1, [2.0, -0.3], [0, 0]), Person(2, [2.0, 0.3], [0, 0]),
              Person(3, [2.4, 0.0], [0, 0]), Person(4, [3.0, 1.6], [0, 0])]
    scene = plan(robot, people, CometParams())
    path = np.array([[0, 0], [0.5, 0.1], [1.0, 0.3]])
    out = cv.scene_markers(scene, path, "odom", 3.0)
    assert out.markers[0].action == Marker.DELETEALL
    groups = [m for m in out.markers if m.ns == "groups"]
    assert len(groups) == len(scene.reports)
    levels = []
    for m, rep in zip(groups, scene.reports, strict=True):
        level = rep.cohesion.level if rep.cohesion else None
        levels.append(level)
        assert (m.color.r, m.color.g, m.color.b) == pytest.approx(cv.LEVEL_COLOURS[level][:3])
        assert len(m.points) == rep.group.size
    assert "high" in levels and None in levels          # the trio and the individual
    pfz = [m for m in out.markers if m.ns == "pfz"]
    assert len(pfz) == len(scene.zones) >= 1
    for m, z in zip(pfz, scene.zones, strict=True):
        assert m.type == Marker.LINE_STRIP and len(m.points) == len(z.vertices) + 1
    traj = [m for m in out.markers if m.ns == "trajectory"]
    assert len(traj) == 1 and len(traj[0].points) == 3
    assert all(m.header.frame_id == "odom" for m in out.markers)


def test_status_array():
    arr = cv.status_array(1.0, "comet_planner: planner", "warn", "stopped: odometry",
                          {"mode": "avoid", "solve_time_ms": 1.234567891, "reason": None})
    st = arr.status[0]
    assert st.level == b"\x01" and st.message == "stopped: odometry"
    assert {kv.key: kv.value for kv in st.values} == {"mode": "avoid",
                                                       "solve_time_ms": "1.23457",
                                                       "reason": ""}
    with pytest.raises(ValueError, match="level"):
        cv.status_array(0.0, "x", "fatal", "", {})


def _image(arr: np.ndarray, encoding: str, pad: int = 0) -> Image:
    msg = Image()
    msg.height, msg.width = arr.shape[:2]
    msg.encoding = encoding
    row = arr.reshape(arr.shape[0], -1).view(np.uint8)
    row = np.hstack([row, np.zeros((arr.shape[0], pad), np.uint8)])
    msg.step = row.shape[1]
    msg.data = row.tobytes()
    return msg


def test_images_with_row_padding_and_depth_units():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    msg = _image(rgb, "rgb8", pad=4)
    np.testing.assert_array_equal(cv.image_to_array(msg), rgb)
    np.testing.assert_array_equal(bgr_from_image(msg), rgb[:, :, ::-1])
    mm = np.array([[0, 1500], [2000, 65535]], dtype=np.uint16)
    np.testing.assert_allclose(cv.depth_to_metres(_image(mm, "16UC1")),
                               [[0, 1.5], [2.0, 65.535]], rtol=1e-6)
    m = np.array([[np.nan, 1.25], [np.inf, 2.0]], dtype=np.float32)
    np.testing.assert_allclose(cv.depth_to_metres(_image(m, "32FC1")), [[0, 1.25], [0, 2.0]])
    with pytest.raises(ValueError, match="encoding"):
        cv.image_to_array(_image(rgb, "yuv422"))


def test_rgbd_frame_from_messages():
    info = CameraInfo()
    info.k = [500.0, 0.0, 2.0, 0.0, 510.0, 1.5, 0.0, 0.0, 1.0]
    assert cv.intrinsics_from_camera_info(info) == (500.0, 510.0, 2.0, 1.5)
    color = _image(np.zeros((3, 4, 3), np.uint8), "bgr8")
    color.header.stamp = cv.seconds_to_time(7.5)
    depth = _image(np.full((3, 4), 1000, np.uint16), "16UC1")
    odo = cv.odometry_to_state(cv.state_to_odometry(7.5, 1.0, 2.0, 0.5, 0.0, 0.0))
    frame = frame_from_messages(color, depth, info, odo)
    assert frame.timestamp == 7.5 and frame.depth.max() == pytest.approx(1.0)
    assert (frame.odometry.x, frame.odometry.y, frame.odometry.yaw) == (1.0, 2.0, 0.5)


def test_pose_array_from_cdr_reads_what_rclpy_writes():
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(2)
    for n, frame in [(0, ""), (1, "o"), (3, "odom"), (5, "abc"), (2000, "a_longer_frame")]:
        P = rng.uniform(-50, 50, (n, 2))
        msg = cv.pose_array_from_positions(12.5, P, frame_id=frame)
        stamp, got_frame, Q = cv.pose_array_from_cdr(serialize_message(msg))
        assert got_frame == frame and stamp == pytest.approx(12.5)
        np.testing.assert_array_equal(Q, P)
    data = serialize_message(cv.pose_array_from_positions(1.0, rng.uniform(0, 1, (4, 2))))
    with pytest.raises(ValueError, match="truncated"):
        cv.pose_array_from_cdr(data[:-20])
    with pytest.raises(ValueError, match="people"):
        cv.pose_array_from_cdr(b"\x00")


def test_marker_array_is_the_shared_builders():
    from comet_opt.markers import marker_messages, scene_markers

    robot = RobotState([0, 0], 0.0, [0.46, 0], [7, 0])
    people = [Person(1, [2.0, -0.3], [0, 0]), Person(2, [2.0, 0.3], [0, 0]),
              Person(3, [2.4, 0.0], [0, 0])]
    specs = scene_markers(plan(robot, people, CometParams()), [[0, 0], [1, 0]])
    out = cv.marker_array(specs, "odom", 2.0)
    ref = marker_messages(specs, "odom", 2.0)
    assert len(out.markers) == len(ref)
    for m, r in zip(out.markers[1:], ref[1:], strict=True):
        assert (m.ns, m.id, m.type) == (r["ns"], r["id"], r["type"])
        assert [(p.x, p.y, p.z) for p in m.points] == [(p["x"], p["y"], p["z"])
                                                       for p in r["points"]]
        assert (m.scale.x, m.lifetime.nanosec) == (r["scale"]["x"], r["lifetime"]["nanosec"])
    assert {m.ns for m in out.markers} >= {"groups", "pfz", "target", "deviation",
                                           "trajectory"}
    # the builder's type constants are visualization_msgs/Marker's
    assert (Marker.ARROW, Marker.LINE_STRIP, Marker.SPHERE_LIST, Marker.DELETEALL) == (0, 4, 7, 3)
