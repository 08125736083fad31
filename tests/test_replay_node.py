"""``comet-opt replay-node``: a recorded crowd fed to the comet_planner node on loopback.

The graph test makes a recording with ``simulate --mcap``, replays 3 s of it into the node
(a separate process, as ``ros2 run`` starts it) and reads the output back with the mcap ROS 2
reader; ``comet-opt replay-node`` itself (the launcher) runs in the bad-input test. Network
rule: the replay fixes ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` itself; the tests also give
it a random ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")
pytest.importorskip("mcap_ros2", reason="the MCAP reader (extra [mcap]) is not installed")
pytest.importorskip("yaml", reason="PyYAML (extra [yaml]) is not installed")

from comet_opt.cli import main as cli_main  # noqa: E402
from comet_opt.commands.replay_node import add_arguments, to_argv  # noqa: E402
from comet_opt.evaluation.recording import read_recording  # noqa: E402
from comet_opt.models.profiles import get_profile  # noqa: E402
from comet_opt_ros.replay import (  # noqa: E402
    PeopleFrame,
    ReplayError,
    check_commands,
    closest_approach,
    crowd_from_recording,
    crowd_from_sequence,
    loopback_environment,
    node_parameters,
)
from comet_opt_ros.replay import run as replay_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROFILE = get_profile("turtlebot4")
PERIOD = 1.0 / 20.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A corridor trial written by ``simulate --mcap`` (TurtleBot 2, six people)."""
    out = tmp_path_factory.mktemp("sim") / "sim"
    assert cli_main(["simulate", "--scenario", "corridor", "--peds", "6", "--trials", "1",
                     "--planners", "dwa", "--jobs", "1", "--no-figures", "--no-progress",
                     "--mcap", "--out", str(out)]) == 0
    return out / "figure_dwa.mcap"


def _ros_env() -> dict[str, str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(random.SystemRandom().randint(1, 100)))
    env.pop("ROS_STATIC_PEERS", None)
    return env


# -- the replay on a graph ---------------------------------------------------------------------
def test_a_recorded_crowd_replays_into_the_node(recording, tmp_path, monkeypatch, capsys):
    """In this process (its own rclpy context; the node is a separate process either way);
    the ``comet-opt replay-node`` launcher runs in the bad-input test."""
    for key, value in _ros_env().items():
        monkeypatch.setenv(key, value)
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    out = tmp_path / "replay"
    rc = replay_run([str(recording), "--out", str(out), "--duration", "5", "--speed", "1"])
    printed = capsys.readouterr()
    assert rc == 0, printed.out + printed.err
    assert "within the limits" in printed.out
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == ["node.log", "replay.mcap", "summary.json"]
    assert summary["node"]["exit_status"] == 0 and summary["final_command_zero"]
    assert summary["commands"]["within_limits"] and summary["goal"]["position"] == [19.0, 0.0]

    # the output decodes with the mcap ROS 2 reader, the node's messages as received
    rec = read_recording(out / "replay.mcap")
    assert rec.schemas == {
        "/cmd_vel": "geometry_msgs/msg/TwistStamped", "/comet/markers":
        "visualization_msgs/msg/MarkerArray", "/diagnostics":
        "diagnostic_msgs/msg/DiagnosticArray", "/odom": "nav_msgs/msg/Odometry",
        "/tf": "tf2_msgs/msg/TFMessage", "/people": "geometry_msgs/msg/PoseArray",
        "/goal_pose": "geometry_msgs/msg/PoseStamped"}
    assert {t: rec.count(t) for t in rec.schemas} == summary["recorded"]
    assert rec.metadata["rosbag2"] == {"ROS_DISTRO": "jazzy"}
    cmds = np.array([(t, m.twist.linear.x, m.twist.angular.z)
                     for t, m in rec.messages["/cmd_vel"]])
    assert len(cmds) >= 40                        # ~20 Hz over 5 s, planned by the node
    assert np.count_nonzero(cmds[:, 1] > 0.3) >= 20
    assert any("driving" in m.status[0].message for _, m in rec.messages["/diagnostics"])

    # within the TurtleBot 4 profile, checked here from the recorded messages
    v, w = cmds[:, 1], cmds[:, 2]
    assert v.min() >= 0.0 and v.max() <= PROFILE.max_v + 1e-9
    assert np.abs(w).max() <= PROFILE.max_omega + 1e-9
    moving = (v[1:] != 0.0) | (w[1:] != 0.0)            # stops are exactly zero, unlimited
    assert np.abs(np.diff(v))[moving].max() <= PROFILE.max_accel * PERIOD + 1e-9
    assert np.abs(np.diff(w))[moving].max() <= PROFILE.max_alpha * PERIOD + 1e-9

    # closed loop: each odometry sample carries the last command received before it
    odom = [(t, m.twist.twist.linear.x, m.pose.pose.position.x)
            for t, m in rec.messages["/odom"]]
    for t, v_odom, _ in odom[1:]:
        before = cmds[cmds[:, 0] < t - 1e-9]
        assert v_odom == (before[-1, 1] if len(before) else 0.0)
    assert odom[-1][2] - odom[0][2] > 0.6                     # the base drove ~1 m

    # the people fed are the recording's, at the recording's times plus the clock offset
    src = read_recording(recording, topics=["/people"]).messages["/people"]
    shift = summary["clock_offset_s"]
    fed = rec.messages["/people"]
    assert len(fed) == 26                                # 0.0, 0.2, ..., 5.0 s
    for (t_in, m_in), (t_out, m_out) in zip(src, fed, strict=False):
        assert t_out == pytest.approx(t_in + shift, abs=1e-6)
        assert [(p.position.x, p.position.y) for p in m_out.poses] == \
            [(p.position.x, p.position.y) for p in m_in.poses]


def test_bad_input_is_one_line_and_exit_2(recording, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"no mcap here")
    # (the other messages are the pure functions', tested below)
    cases = {
        "not an MCAP file": [str(bad)],
        "unknown model 'turtlebot9'": [str(recording), "--robot", "turtlebot9"],
    }
    procs = {what: subprocess.Popen(
        [sys.executable, "-m", "comet_opt.cli", "replay-node", *argv, "--out",
         str(tmp_path / f"out{k}")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=_ros_env()) for k, (what, argv) in enumerate(cases.items())}
    for what, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 2, (what, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("comet-opt replay-node: error: "), lines
        assert what in lines[0] and stdout == ""
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(("out", ".out"))]


# -- pure parts --------------------------------------------------------------------------------
def test_command_line_round_trips():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    for argv in (["rec.mcap", "--out", "o"],
                 ["--sequence", "hotel", "--seed", "3", "--out", "o", "--robot", "turtlebot2",
                  "--speed", "2.5", "--duration", "7", "--goal", "1", "-2.5", "--start", "0",
                  "0", "0.3", "-p", "planner:=mpc-comet", "-p", "rate:=10.0", "--overwrite"],
                 ["r.mcap", "--out", "o", "--odom", "recorded", "--params", "x.yaml"]):
        args = parser.parse_args(argv)
        assert parser.parse_args(to_argv(args)) == args


def test_check_commands_finds_each_kind_of_excess():
    dv, dw = PROFILE.max_accel * PERIOD, PROFILE.max_alpha * PERIOD
    ramp = [(0.05 * k, min(k * dv, PROFILE.max_v), 0.0) for k in range(12)]
    ok = check_commands(np.array(ramp + [(0.6, 0.0, 0.0)]), PROFILE, PERIOD)
    assert ok["within_limits"] and ok["count"] == 13     # the stop to zero is not limited
    cases = {"v = ": (0.2, PROFILE.max_v + 0.01, 0.0), "|omega|": (0.2, 0.1, 2.0),
             "|dv|": (0.05, 2.5 * dv, 0.0), "|domega|": (0.05, 0.0, 2.5 * dw)}
    for what, row in cases.items():
        r = check_commands(np.array([(0.0, 0.0, 0.0), row]), PROFILE, PERIOD)
        assert not r["within_limits"], what
        assert any(what in v["what"] for v in r["first_violations"]), (what, r)
    back = check_commands(np.array([(0.0, 0.0, 0.0), (0.05, -0.01, 0.0)]), PROFILE, PERIOD)
    assert not back["within_limits"]
    assert check_commands(np.array([(0.0, 0.0, 0.0), (0.05, -0.01, 0.0)]), PROFILE, PERIOD,
                          allow_reverse=True)["within_limits"] == (PROFILE.max_reverse >= 0.01)


def test_closest_approach_interpolates_the_path():
    robot = np.array([(0.0, 0.0, 0.0), (2.0, 2.0, 0.0)])
    frames = [PeopleFrame(1.0, None, "odom", np.array([[1.0, 0.5], [5.0, 5.0]]), np.zeros(2)),
              PeopleFrame(3.0, None, "odom", np.array([[2.0, 0.1]]), np.zeros(1))]
    r = closest_approach(robot, frames, contact=0.6)
    assert r["min_distance"] == pytest.approx(0.5) and r["at"] == 1.0
    assert r["contact_frames"] == 1                  # the frame at 3 s is outside the path


def test_loopback_environment():
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "10.0.0.2"}
    notes = loopback_environment(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env and 1 <= int(env["ROS_DOMAIN_ID"]) <= 100
    assert len(notes) == 3
    env = {"ROS_DOMAIN_ID": "42"}
    loopback_environment(env)
    assert env == {"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def test_node_parameters_force_the_replay_inputs(tmp_path):
    config = ROOT / "ros_bridge" / "config" / "turtlebot2.yaml"
    settings, extra, notes = node_parameters(config, ["people_source:=rgbd", "rate:=10.0"])
    assert settings.profile.name == "turtlebot2" and settings.rate == 10.0
    assert extra == {"people_source": "pose_array", "rate": 10.0, "use_sim_time": True}
    assert notes and "rgbd -> pose_array" in notes[0]
    with pytest.raises(ReplayError, match=r"^node parameter comet\.gamma:"):
        node_parameters(config, ["comet.gamma:=-1"])
    with pytest.raises(ReplayError, match=r"^--param: expected NAME:=VALUE"):
        node_parameters(config, ["rate=3"])


def test_recording_errors_name_the_file_and_topic(recording, tmp_path):
    crowd = crowd_from_recording(recording)
    assert crowd.start == (1.0, 0.0, 0.0) and crowd.goal == (19.0, 0.0)
    assert len(crowd.people) == len(crowd.odometry) == len(crowd.commands) + 1
    with pytest.raises(ReplayError, match=r"/tf is tf2_msgs/msg/TFMessage .*expected nav_msgs"):
        crowd_from_recording(recording, odom_topic="/tf")
    from mcap.writer import Writer

    empty = tmp_path / "empty.mcap"
    with open(empty, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        w.finish()
    with pytest.raises(ReplayError, match=r"empty\.mcap: no /people topic"):
        crowd_from_recording(empty)
    assert crowd_from_recording(recording, goal=(3.0, 4.0)).goal == (3.0, 4.0)


def test_sequence_crowd_is_the_replay_scenario(data_dir):
    from comet_opt.simulation.crowd import ReplayCrowdModel
    from comet_opt.simulation.scenario import replay

    crowd = crowd_from_sequence("eth", 0, data_dir, rate=10.0, duration=5.0)
    sc = replay("eth", 0, data_dir)
    assert crowd.start == (*map(float, sc.start), float(sc.heading))
    assert crowd.goal == tuple(map(float, sc.goal))
    assert [fr.t for fr in crowd.people] == pytest.approx(np.arange(51) * 0.1)
    P, V = ReplayCrowdModel(sc.crowd).state_at(2.5)
    present = np.all(np.isfinite(P), axis=1)
    np.testing.assert_allclose(crowd.people[25].positions, P[present])
    yaws = np.arctan2(V[present, 1], V[present, 0])
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in
               zip(crowd.people[25].yaws, yaws, strict=True))
    with pytest.raises(ReplayError, match="--data-dir"):
        crowd_from_sequence("eth", 0, data_dir / "nowhere")
