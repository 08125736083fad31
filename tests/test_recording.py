"""MCAP recordings of simulated trials: ROS 2 schemas, counts, commands, the shared markers."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the MCAP writer (extra [mcap]) is not installed")

from comet_opt.evaluation.recording import (  # noqa: E402
    TOPICS,
    StepRecorder,
    read_recording,
    write_recording,
)
from comet_opt.evaluation.ros2_schemas import DEFINITIONS, dependencies, schema_text  # noqa: E402
from comet_opt.evaluation.trials import EvalConfig, TrialSpec, simulate_spec  # noqa: E402
from comet_opt.markers import marker_messages  # noqa: E402

SPEC = TrialSpec("corridor", 20, "dwa-comet", 0)    # has avoid and fallback steps


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    recorder = StepRecorder()
    tr = simulate_spec(SPEC, EvalConfig(), record=recorder)
    path = recorder.write(tr, tmp_path_factory.mktemp("rec") / "trial.mcap")
    return tr, recorder, path


def test_topics_schemas_and_counts(recorded):
    tr, _, path = recorded
    rec = read_recording(path)
    assert rec.schemas == dict(TOPICS)
    T, steps = len(tr.t), len(tr.command)
    assert steps == T - 1 > 10
    counts = {topic: rec.count(topic) for topic in TOPICS}
    assert counts == {"/odom": T, "/tf": T, "/people": T, "/cmd_vel": steps,
                      "/comet/markers": steps, "/goal_pose": 1}
    assert rec.metadata["rosbag2"] == {"ROS_DISTRO": "jazzy"}
    assert rec.metadata["comet_opt"]["planner"] == "dwa-comet"


def test_commands_poses_and_stamps_equal_the_trial(recorded):
    tr, _, path = recorded
    rec = read_recording(path)
    cmds = np.array([(m.linear.x, m.angular.z) for _, m in rec.messages["/cmd_vel"]])
    np.testing.assert_array_equal(cmds, tr.command)
    times = np.array([t for t, _ in rec.messages["/cmd_vel"]])
    np.testing.assert_allclose(times, tr.t[:-1], atol=1e-9)
    odom = rec.messages["/odom"]
    for k in (0, len(odom) // 2, len(odom) - 1):
        t, m = odom[k]
        stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        assert stamp == pytest.approx(tr.t[k], abs=1e-9) and t == pytest.approx(tr.t[k])
        assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
        p = m.pose.pose
        assert (p.position.x, p.position.y) == pytest.approx(tuple(tr.position[k]))
        yaw = 2.0 * math.atan2(p.orientation.z, p.orientation.w)
        assert math.cos(yaw - tr.heading[k]) == pytest.approx(1.0)
        assert m.twist.twist.linear.x == pytest.approx(tr.v[k])
        tf = rec.messages["/tf"][k][1].transforms[0]
        assert tf.transform.translation.x == pytest.approx(tr.position[k, 0])
        people = rec.messages["/people"][k][1]
        present = np.all(np.isfinite(tr.people_position[k]), axis=1)
        got = np.array([(q.position.x, q.position.y) for q in people.poses]).reshape(-1, 2)
        np.testing.assert_allclose(got, tr.people_position[k][present])
    goal = rec.messages["/goal_pose"][0][1].pose.position
    assert (goal.x, goal.y) == pytest.approx(tuple(tr.scenario.goal))


def test_markers_are_the_builders_for_the_plan_that_drove_each_step(recorded):
    tr, recorder, path = recorded
    rec = read_recording(path, topics=["/comet/markers"])
    arrays = [m for _, m in rec.messages["/comet/markers"]]
    assert len(arrays) == len(recorder.markers)
    namespaces = set()
    for k in (0, len(arrays) // 3, len(arrays) - 1):
        expected = marker_messages(recorder.markers[k], "odom", tr.t[k])
        got = arrays[k].markers
        assert [m.ns for m in got] == [e.get("ns", "") for e in expected]
        assert got[0].action == 3                                     # DELETEALL
        for m, e in zip(got[1:], expected[1:], strict=True):
            assert m.type == e["type"]
            np.testing.assert_allclose([(p.x, p.y) for p in m.points],
                                       [(p["x"], p["y"]) for p in e["points"]])
            assert m.color.r == pytest.approx(e["color"]["r"], abs=1e-6)
    for a in arrays:
        namespaces |= {m.ns for m in a.markers}
    # the crowd's groups by cohesion, their zones, the chosen deviation, the path, the walls
    assert {"groups", "pfz", "target", "deviation", "trajectory", "walls"} <= namespaces


def test_recorded_bytes_deserialize_as_the_real_ros_types(recorded):
    """The CDR written from the text schemas is what rclpy's own types read."""
    pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")
    from geometry_msgs.msg import PoseArray, PoseStamped, Twist
    from mcap.reader import make_reader
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    classes = {"/odom": Odometry, "/people": PoseArray, "/cmd_vel": Twist,
               "/comet/markers": MarkerArray, "/goal_pose": PoseStamped}
    tr, _, path = recorded
    seen: dict[str, int] = {}
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            cls = classes.get(channel.topic)
            if cls is None:
                continue
            msg = deserialize_message(message.data, cls)
            k = seen.get(channel.topic, 0)
            seen[channel.topic] = k + 1
            if channel.topic == "/cmd_vel":
                assert (msg.linear.x, msg.angular.z) == tuple(tr.command[k])
            if channel.topic == "/comet/markers":
                assert msg.markers[0].action == 3
    assert set(seen) == set(classes)


def test_schema_definitions_match_the_installed_msg_files():
    share = Path(sys.prefix) / "share"
    checked = 0
    for name, text in DEFINITIONS.items():
        pkg, typ = name.split("/")
        f = share / pkg / "msg" / f"{typ}.msg"
        if not f.is_file():
            continue
        lines = [ln.split("#")[0].rstrip() for ln in f.read_text().splitlines()]
        assert [ln for ln in lines if ln.strip()] == text.splitlines(), name
        checked += 1
    if checked == 0:
        pytest.skip("no ROS 2 .msg files installed (extra [ros])")
    assert checked >= len(DEFINITIONS) - 1      # all but tf2_msgs/TFMessage (no wheel here)


def test_schema_text_lists_each_dependency_once():
    text = schema_text("visualization_msgs/msg/MarkerArray")
    deps = dependencies("visualization_msgs/msg/MarkerArray")
    assert deps[0] == "visualization_msgs/Marker"
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point",
                "sensor_msgs/CompressedImage", "visualization_msgs/MeshFile"):
        assert text.count(f"MSG: {dep}\n") == 1
    with pytest.raises(KeyError, match="datatype"):
        schema_text("foo_msgs/msg/Bar")


def test_write_refuses_markers_of_the_wrong_length(recorded, tmp_path):
    tr, recorder, _ = recorded
    with pytest.raises(ValueError, match="markers"):
        write_recording(tr, tmp_path / "x.mcap", recorder.markers[:-1])
    assert not list(tmp_path.iterdir())                     # nothing half-written


def test_unreadable_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="bad.mcap"):
        read_recording(bad)


def test_simulate_writes_the_figure_recording(tmp_path):
    out = tmp_path / "sim"
    proc = subprocess.run(
        [sys.executable, "-m", "comet_opt.cli", "simulate", "--scenario", "corridor",
         "--peds", "6", "--trials", "1", "--planners", "dwa-comet", "--jobs", "1",
         "--no-figures", "--no-progress", "--mcap", "--mcap-all", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    fig = out / "figure_dwa-comet.mcap"
    assert f"mcap: {fig}" in proc.stdout
    rec = read_recording(fig, topics=["/cmd_vel"])
    assert rec.count("/cmd_vel") > 5
    every = sorted(p.name for p in (out / "mcap").iterdir())
    assert every == ["corridor_6_dwa-comet_0.mcap"]
    # the sweep's recording is the same trial as the figure's
    a = read_recording(out / "mcap" / every[0], topics=["/cmd_vel"]).messages["/cmd_vel"]
    b = rec.messages["/cmd_vel"]
    assert [(m.linear.x, m.angular.z) for _, m in a] == [(m.linear.x, m.angular.z)
                                                         for _, m in b]
