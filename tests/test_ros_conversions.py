"""ROS bridge without a graph: conversions, tracker, safety, settings, configs, launch file."""

from __future__ import annotations

import ast
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")

from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from comet_opt.core.params import CometParams  # noqa: E402
from comet_opt.core.types import Person, RobotState  # noqa: E402
from comet_opt.method.scene import plan  # noqa: E402
from comet_opt.models.profiles import RobotProfile  # noqa: E402
from comet_opt_ros import conversions as cv  # noqa: E402
from comet_opt_ros.rgbd import bgr_from_image, frame_from_messages  # noqa: E402
from comet_opt_ros.safety import (  # noqa: E402
    EmergencyStopLatch,
    Watchdog,
    limit_command,
)
from comet_opt_ros.settings import (  # noqa: E402
    PlannerNodeSettings,
    SettingsError,
    flatten_ros_yaml,
)
from comet_opt_ros.tracking import PoseArrayTracker, PoseTrackerSettings  # noqa: E402

ROS_DIR = Path(__file__).resolve().parents[1] / "ros_bridge"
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


# -- tracker -----------------------------------------------------------------------------------
def test_tracker_keeps_ids_and_estimates_velocity_in_any_order():
    tr = PoseArrayTracker(PoseTrackerSettings(gate=0.8))
    rng = np.random.default_rng(3)
    P0 = np.array([[1.0, 0.0], [1.0, 1.0], [4.0, -1.0]])
    V = np.array([[0.5, 0.0], [0.0, -0.3], [-1.0, 0.2]])
    ids = None
    for k in range(30):
        t = 0.1 * k
        P = P0 + V * t
        order = rng.permutation(3)
        people = tr.step(t, P[order])
        got = {p.id: p for p in people}
        if ids is None:
            ids = {tuple(P0[order[j]]): people[j].id for j in range(3)}
            assert sorted(got) == [1, 2, 3]
        assert sorted(got) == [1, 2, 3]
    for j in range(3):
        p = got[ids[tuple(P0[j])]]
        np.testing.assert_allclose(p.velocity, V[j], atol=1e-6)
        np.testing.assert_allclose(p.position, P0[j] + V[j] * 2.9, atol=1e-6)


def test_tracker_new_tracks_static_then_dropped_after_max_age():
    tr = PoseArrayTracker(PoseTrackerSettings(max_age=0.5))
    (p,) = tr.step(0.0, [[0.0, 0.0]])
    assert p.id == 1 and p.speed == 0.0
    (q,) = tr.step(0.1, [[5.0, 0.0]])          # outside the gate: a new person
    assert q.id == 2
    (r,) = tr.step(1.0, [[0.05, 0.0]])         # person 1 was dropped after 0.5 s unseen
    assert r.id == 3
    with pytest.raises(ValueError, match="earlier"):
        tr.step(0.5, [[0.0, 0.0]])


def test_tracker_settings_name_the_field():
    with pytest.raises(ValueError, match="tracker.alpha"):
        PoseTrackerSettings(alpha=0.0)


# -- safety ------------------------------------------------------------------------------------
LIM = RobotProfile("test", max_v=0.46, max_omega=1.9, max_accel=1.0, max_alpha=2.0, radius=0.2,
                  max_reverse=0.1)


def test_limit_command_speed_and_acceleration():
    out = limit_command(2.0, -5.0, (0.0, 0.0), LIM, 0.05)
    assert (out.v, out.omega) == pytest.approx((0.05, -0.1))
    assert "speed" in out.clipped and "acceleration" in out.clipped
    out = limit_command(0.3, 0.2, (0.3, 0.15), LIM, 0.05)
    assert (out.v, out.omega, out.clipped) == (0.3, 0.2, "")
    assert limit_command(-0.2, 0.0, (0.0, 0.0), LIM, 0.05).v == 0.0     # no reverse
    # reversing, when allowed, down to the profile's max_reverse (the one robot model)
    assert limit_command(-0.05, 0.0, (0.0, 0.0), LIM, 0.5, allow_reverse=True).v == \
        pytest.approx(-0.05)
    assert limit_command(-0.2, 0.0, (0.0, 0.0), LIM, 0.5, allow_reverse=True).v == \
        pytest.approx(-0.1)


def test_limit_command_nan_brakes_within_limits():
    out = limit_command(float("nan"), 0.3, (0.4, 1.0), LIM, 0.05)
    assert out.clipped.startswith("nan")
    assert (out.v, out.omega) == pytest.approx((0.35, 0.9))


def test_limit_command_random_sequences_stay_within_limits():
    rng = np.random.default_rng(0)
    prev = (0.0, 0.0)
    for _ in range(2000):
        v, w = rng.normal(0, 2, 2)
        if rng.random() < 0.05:
            v = float("inf") if rng.random() < 0.5 else float("nan")
        out = limit_command(v, w, prev, LIM, 0.05)
        assert 0.0 <= out.v <= LIM.max_v and abs(out.omega) <= LIM.max_omega
        assert abs(out.v - prev[0]) <= LIM.max_accel * 0.05 + 1e-12
        assert abs(out.omega - prev[1]) <= LIM.max_alpha * 0.05 + 1e-12
        prev = (out.v, out.omega)


def test_watchdog_reasons():
    wd = Watchdog(odom_timeout=0.5, people_timeout=1.0)
    assert wd.reason(10.0, None, None) == "no odometry received yet"
    assert "no people" in wd.reason(10.0, 9.9, None)
    assert wd.reason(10.0, 9.8, 9.5) == ""
    assert wd.reason(10.0, 9.4, 9.5).startswith("odometry is 0.60 s old")
    assert wd.reason(10.0, 9.8, 8.5).startswith("people data are 1.50 s old")
    assert Watchdog(0.5, None).reason(10.0, 9.8, None) == ""


def test_emergency_stop_latches_until_false():
    e = EmergencyStopLatch()
    assert e.update(True) and e.latched
    assert not e.update(True) and e.latched
    assert e.update(False) and not e.latched


# -- settings, configs and launch file ---------------------------------------------------------
def test_settings_from_profile_and_overrides():
    s = PlannerNodeSettings.from_parameters({"robot_profile": "turtlebot2"})
    assert s.cmd_topic == "commands/velocity" and not s.cmd_stamped
    assert (s.limits.max_v, s.limits.max_accel) == (0.7, 0.3)
    s = PlannerNodeSettings.from_parameters({"robot_profile": "turtlebot4", "max_v": 0.31,
                                             "cmd_type": "Twist", "comet.gamma": 2})
    assert s.limits.max_v == 0.31 and not s.cmd_stamped and s.comet.gamma == 2.0
    s = PlannerNodeSettings.from_parameters({"robot_profile": "", "max_v": 0.5,
                                             "max_omega": 1.0, "max_accel": 0.5,
                                             "max_alpha": 1.0, "robot_radius": 0.2})
    assert s.profile.name == "custom" and s.cmd_stamped


@pytest.mark.parametrize("values, name", [
    ({"robot_profile": "roomba"}, "robot_profile"),
    ({"robot_profile": "", "max_v": 0.5}, "max_omega"),
    ({"rate": 0.0}, "rate"),
    ({"rate": "fast"}, "rate"),
    ({"odom_timeout": -1.0}, "odom_timeout"),
    ({"cmd_type": "Twist3D"}, "cmd_type"),
    ({"people_source": "lidar"}, "people_source"),
    ({"trigger": "often"}, "trigger"),
    ({"comet.gamma": -1.0}, "comet.gamma"),
    ({"comet.constraint": "fuzzy"}, "comet.constraint"),
    ({"comet.gama": 1.0}, "comet.gama"),
    ({"tracker.gate": 0.0}, "tracker.gate"),
    ({"allow_reverse": "yes"}, "allow_reverse"),
    ({"max_v": float("nan")}, "max_v"),
])
def test_settings_errors_name_the_parameter(values, name):
    with pytest.raises(SettingsError) as info:
        PlannerNodeSettings.from_parameters(values)
    assert str(info.value).startswith(f"{name}:")


def test_every_turtlebot_has_a_config():
    assert {p.stem for p in CONFIGS} == {"turtlebot4", "turtlebot3_burger",
                                         "turtlebot3_waffle", "turtlebot2"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_configs_load_and_validate(path):
    flat = flatten_ros_yaml(yaml.safe_load(path.read_text()))
    s = PlannerNodeSettings.from_parameters(flat)
    assert s.profile.name == flat["robot_profile"]
    assert s.cmd_stamped == (path.stem != "turtlebot2")
    from comet_opt_ros.planner_node import build_planner

    assert hasattr(build_planner(s), "step")


def test_flatten_ros_yaml_rejects_a_file_without_the_node():
    with pytest.raises(SettingsError, match="ros__parameters"):
        flatten_ros_yaml({"other_node": {"ros__parameters": {}}})
    assert flatten_ros_yaml({"/**": {"ros__parameters": {"a": {"b": 1}}}}) == {"a.b": 1}


def test_launch_file_compiles_and_describes_the_node(monkeypatch, tmp_path):
    """No ``launch`` package in the wheels: run it against minimal stand-ins that record."""
    src = (ROS_DIR / "launch" / "comet_planner.launch.py").read_text()
    ast.parse(src)
    compile(src, "comet_planner.launch.py", "exec")

    class Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    mods = {
        "ament_index_python": types.ModuleType("ament_index_python"),
        "ament_index_python.packages": types.ModuleType("ament_index_python.packages"),
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.conditions": types.ModuleType("launch.conditions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
    }
    mods["ament_index_python.packages"].get_package_share_directory = lambda pkg: str(tmp_path)
    mods["launch"].LaunchDescription = lambda actions: list(actions)
    mods["launch.actions"].DeclareLaunchArgument = Rec
    for name in ("IfCondition", "UnlessCondition"):
        setattr(mods["launch.conditions"], name, Rec)
    for name in ("LaunchConfiguration", "PathJoinSubstitution", "PythonExpression"):
        setattr(mods["launch.substitutions"], name, Rec)
    mods["launch_ros.actions"].Node = Rec
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns: dict = {}
    exec(compile(src, "comet_planner.launch.py", "exec"), ns)
    actions = ns["generate_launch_description"]()
    args = {a.args[0]: a.kwargs for a in actions if not a.kwargs.get("executable")}
    assert set(args) == {"robot", "params_file", "use_sim_time", "namespace"}
    assert set(args["robot"]["choices"]) == {p.stem for p in CONFIGS}
    nodes = [a for a in actions if a.kwargs.get("executable")]
    assert len(nodes) == 2
    for n in nodes:
        assert (n.kwargs["package"], n.kwargs["executable"], n.kwargs["name"]) == \
            ("comet_opt_ros", "comet_planner", "comet_planner")
    setup = ast.parse((ROS_DIR / "setup.py").read_text())
    scripts = [c.value for c in ast.walk(setup) if isinstance(c, ast.Constant)
               and isinstance(c.value, str) and "planner_node:main" in c.value]
    assert scripts, "setup.py must register the comet_planner console script"
