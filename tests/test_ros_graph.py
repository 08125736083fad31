"""The comet_planner node on a ROS 2 graph: fake TurtleBot, fake crowd, watchdog, e-stop.

Network rule: every test sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its own random
``ROS_DOMAIN_ID`` (distinct per xdist worker) before ``rclpy.init``, and uses a fresh
``rclpy.Context``. The fake TurtleBot publishes ``/clock`` and every other node uses sim time,
so runs go several times faster than real time.
"""

from __future__ import annotations

import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from shapely.geometry import MultiPoint, Point  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402

from comet_opt.models.profiles import get_profile  # noqa: E402
from comet_opt_ros.fake_crowd import SCENARIOS, FakeCrowd  # noqa: E402
from comet_opt_ros.fake_turtlebot import FakeTurtleBot  # noqa: E402
from comet_opt_ros.planner_node import CometPlannerNode  # noqa: E402
from comet_opt_ros.settings import NODE_NAME, PlannerNodeSettings, flatten_ros_yaml  # noqa: E402

ROS_DIR = Path(__file__).resolve().parents[1] / "ros_bridge"
#: The TurtleBots with a config/<robot>.yaml (the launch file's ``robot`` choices).
ROBOTS = sorted(p.stem for p in (ROS_DIR / "config").glob("*.yaml"))
PROFILE = get_profile("turtlebot4")             # the World's robot unless a test says otherwise
RATE = 20.0


def _config(robot: str) -> dict:
    """The node's parameters in config/<robot>.yaml, flattened with dots as the node reads a
    ``--params-file`` (SPEC defaults for every ``comet.*`` constant the file leaves out)."""
    path = ROS_DIR / "config" / f"{robot}.yaml"
    return flatten_ros_yaml(yaml.safe_load(path.read_text()))


def _cmd_type(robot: str) -> str:
    """The command type the node takes from config/<robot>.yaml (through its profile)."""
    stamped = PlannerNodeSettings.from_parameters(_config(robot)).cmd_stamped
    return "TwistStamped" if stamped else "Twist"


#: (config, cmd_type) of the scene tests: every TurtleBot with its config's command type
#: (plain Twist on the TurtleBot 2), and the TurtleBot 4 once more with the other type.
SCENE_CASES = [(robot, _cmd_type(robot)) for robot in ROBOTS] + [("turtlebot4", "Twist")]


def _domain_id() -> int:
    """A random domain id in 1..100, distinct between xdist workers of one run."""
    worker = int(re.sub(r"\D", "", os.environ.get("PYTEST_XDIST_WORKER", "gw0")) or 0)
    count = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    return 1 + worker % count + count * random.SystemRandom().randrange(100 // count)


@pytest.fixture
def ros_env(monkeypatch):
    domain = _domain_id()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return domain


@pytest.fixture
def ctx(ros_env):
    context = Context()
    rclpy.init(context=context, domain_id=ros_env)
    yield context
    rclpy.try_shutdown(context=context)


def _p(**kw) -> list[Parameter]:
    return [Parameter(k.replace("__", "."), value=v) for k, v in kw.items()]


class World:
    """Planner node + fake TurtleBot (the clock) + fake crowd + a tester node, one executor."""

    def __init__(self, context, scenario: str, cmd_type: str = "TwistStamped",
                 node_params: dict | None = None, planner_node: bool = True,
                 crowd_params: dict | None = None, wall_period: float = 0.004) -> None:
        self.sc = SCENARIOS[scenario]
        x, y, th = self.sc.start
        # the clock: 1/25 s of simulated time every wall_period (10x real time by default)
        self.robot = FakeTurtleBot(context=context, parameter_overrides=_p(
            publish_clock=True, rate=25.0, wall_period=wall_period, x=x, y=y, theta=th,
            cmd_type=cmd_type, cmd_topic="/cmd_vel"))
        crowd = {"use_sim_time": True, "scenario": scenario, "rate": 10.0, "shuffle": True,
                 **(crowd_params or {})}
        self.crowd = FakeCrowd(context=context, parameter_overrides=_p(**crowd))
        self.tester = rclpy.create_node("tester", context=context)
        self.goal_pub = self.tester.create_publisher(PoseStamped, "goal_pose", 10)
        self.estop_pub = self.tester.create_publisher(Bool, "emergency_stop", 10)
        self.status: list[tuple[float, dict]] = []
        self.tester.create_subscription(DiagnosticArray, "diagnostics", self._on_status, 50)
        self.logs: list[tuple[float, int, str]] = []          # the planner's /rosout lines
        self.tester.create_subscription(
            Log, "/rosout", lambda m: self.logs.append((self.robot.sim_time, m.level, m.msg))
            if m.name == "comet_planner" else None, 100)
        self.nodes = [self.robot, self.crowd, self.tester]
        self.node = None
        if planner_node:
            params = {"use_sim_time": True, "robot_profile": "turtlebot4", "rate": RATE,
                      **(node_params or {}), "cmd_type": cmd_type, "cmd_topic": "/cmd_vel"}
            self.node = CometPlannerNode(context=context, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])
            self.nodes.append(self.node)
        self.executor = SingleThreadedExecutor(context=context)
        for n in self.nodes:
            self.executor.add_node(n)

    def _on_status(self, msg: DiagnosticArray) -> None:
        st = msg.status[0]
        values = {kv.key: kv.value for kv in st.values}
        values["_message"] = st.message
        self.status.append((self.robot.sim_time, values))

    def spin_until(self, cond, sim_timeout: float, wall_timeout: float = 30.0) -> bool:
        t_end = self.robot.sim_time + sim_timeout
        w_end = time.monotonic() + wall_timeout
        while self.robot.sim_time < t_end and time.monotonic() < w_end:
            self.executor.spin_once(timeout_sec=0.01)
            if cond():
                return True
        return False

    def send_goal(self, goal=None) -> None:
        gx, gy = self.sc.goal if goal is None else goal
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.position.y = float(gx), float(gy)

        last = [-math.inf]

        def accepted() -> bool:
            if self.node is not None and self.node._goal is not None:
                return True
            if self.node is None and self.robot.base.v > 0:
                return True
            if self.robot.sim_time - last[0] >= 0.5:       # re-send until it is taken
                self.goal_pub.publish(msg)
                last[0] = self.robot.sim_time
            return False

        # a separate process needs a few wall seconds to start (imports, discovery, and on a
        # fresh numba cache the kernels' compile, about 25 s on these machines)
        assert self.spin_until(accepted, sim_timeout=600.0, wall_timeout=90.0), \
            "goal never reached the node"

    def commands(self) -> np.ndarray:
        return np.array(self.robot.commands, dtype=float).reshape(-1, 3)

    def close(self) -> None:
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()


def _at_goal(world: World, tol: float = 0.4, goal=None) -> bool:
    b = world.robot.base
    gx, gy = world.sc.goal if goal is None else goal
    return math.hypot(b.x - gx, b.y - gy) <= tol


def _assert_within_limits(cmds: np.ndarray, profile=PROFILE) -> None:
    """Speeds within the profile; accelerations too, except into an exact zero: a stop
    (watchdog, e-stop, deadline) is the one change that is never limited (docs/ros.md)."""
    assert np.all(np.isfinite(cmds))
    v, w = cmds[:, 1], cmds[:, 2]
    assert v.min() >= 0.0 and v.max() <= profile.max_v + 1e-9
    assert np.abs(w).max() <= profile.max_omega + 1e-9
    limited = ~((v[1:] == 0.0) & (w[1:] == 0.0))
    assert np.all(np.abs(np.diff(v))[limited] <= profile.max_accel / RATE + 1e-9)
    assert np.all(np.abs(np.diff(w))[limited] <= profile.max_alpha / RATE + 1e-9)


def _people_along(world: World) -> tuple[np.ndarray, np.ndarray]:
    """Robot positions and the people's positions at the same (sim) times."""
    H = np.array(world.robot.base.history)
    t0 = world.crowd.t0 or 0.0
    people = np.array([world.sc.people_at(max(t - t0, 0.0)) for t in H[:, 0]])
    return H, people


def _drive_to_goal(world: World, profile=PROFILE) -> tuple[np.ndarray, np.ndarray]:
    """Send the goal, require arrival within limits; the robot's and people's tracks."""
    s = world.node.settings
    assert s.profile.name == profile.name and s.rate == RATE    # what the limits are checked at
    world.send_goal()
    # 45 s, or twice the straight run at top speed for the slow ones (burger: 32 s at 0.22 m/s)
    straight = math.dist(world.sc.start[:2], world.sc.goal) / profile.max_v
    # the wall-clock guard is generous: a loaded machine slows the simulated clock, not the test
    assert world.spin_until(lambda: world.node._goal is None,
                            sim_timeout=max(45.0, 2.0 * straight), wall_timeout=90.0), \
        f"the robot did not reach the goal: at {world.robot.base}, {world.status[-1:]}"
    assert _at_goal(world)
    _assert_within_limits(world.commands(), profile)
    return _people_along(world)


@pytest.mark.parametrize(("robot", "cmd_type"), SCENE_CASES)
def test_goes_around_a_high_cohesion_group(ctx, robot, cmd_type):
    profile = get_profile(robot)
    world = World(ctx, "high_cohesion", cmd_type, _config(robot))
    try:
        H, people = _drive_to_goal(world, profile)
        group = MultiPoint([tuple(p) for p in world.sc.positions]).convex_hull
        contact = profile.radius + 0.3
        assert all(group.distance(Point(x, y)) > profile.radius for _, x, y, _ in H)
        d = np.hypot(people[:, :, 0] - H[:, None, 1], people[:, :, 1] - H[:, None, 2])
        assert d.min() >= contact
        # CoMet never falls back through the high-cohesion group (nor finds no way, nor does
        # DWA freeze). "avoid" is allowed, no longer required: DWA's navigation function round
        # the standing group takes the robot round it from the start, so at SPEC's inflation
        # (0.5 m) the point p(phi) never enters the group's zone (>= 0.69 m from its hull on
        # every profile) and CoMet's answer stays "free".
        modes = {v.get("mode") for _, v in world.status} - {None}
        assert modes <= {"free", "avoid"}, modes
    finally:
        world.close()


@pytest.mark.parametrize(("robot", "cmd_type"), SCENE_CASES)
def test_goes_through_a_low_cohesion_group(ctx, robot, cmd_type):
    profile = get_profile(robot)
    world = World(ctx, "low_cohesion", cmd_type, _config(robot))
    try:
        H, people = _drive_to_goal(world, profile)
        low = world.sc.groups["low"]
        # where the robot passes the pair, it is between the two members
        gap = people[:, low, :]                            # (T, 2, 2)
        k = int(np.argmin(np.abs(H[:, 1] - gap[:, :, 0].mean(axis=1))))
        y_lo, y_hi = sorted(gap[k, :, 1])
        assert y_lo < H[k, 2] < y_hi
        d = np.hypot(people[:, :, 0] - H[:, None, 1], people[:, :, 1] - H[:, None, 2])
        assert d.min() > profile.radius + 0.2              # no contact with any body
        high = world.sc.groups["high_left"] + world.sc.groups["high_right"]
        for g in (world.sc.groups["high_left"], world.sc.groups["high_right"]):
            hull = MultiPoint([tuple(p) for p in world.sc.positions[list(g)]]).convex_hull
            assert all(hull.distance(Point(x, y)) > 0.5 for _, x, y, _ in H)
        assert d[:, high].min() >= profile.radius + 0.3
        modes = [v.get("mode") for _, v in world.status]
        assert "fallback" in modes
    finally:
        world.close()


def test_watchdog_stops_when_odometry_stops_and_resumes(ctx):
    timeout = 0.5
    world = World(ctx, "empty", node_params={"odom_timeout": timeout})
    try:
        world.send_goal((20.0, 0.0))
        assert world.spin_until(lambda: world.robot.base.v > 0.2, sim_timeout=5.0)
        world.robot.publishing_odometry = False
        t_stop = world.robot.sim_time
        assert world.spin_until(lambda: world.robot.base.v == 0.0, sim_timeout=3.0)
        t_zero = next(t for t, v, _ in world.robot.commands if t > t_stop and v == 0.0)
        # within the timeout, plus one command period and one odometry period of slack
        assert t_zero - t_stop <= timeout + 1.0 / RATE + 1.0 / 25.0 + 1e-6
        assert world.spin_until(
            lambda: any("odometry" in v.get("reason", "") for _, v in world.status),
            sim_timeout=1.0)
        world.spin_until(lambda: False, sim_timeout=1.0)
        assert all(v == 0.0 for t, v, _ in world.robot.commands if t > t_zero)
        # the warning once, not at the command rate (20 Hz before)
        warned = [m for t, level, m in world.logs if t >= t_stop and "odometry" in m
                  and level == Log.WARN]
        assert len(warned) == 1, warned
        world.robot.publishing_odometry = True
        assert world.spin_until(lambda: world.robot.base.v > 0.1, sim_timeout=3.0)
    finally:
        world.close()


def test_people_timeout_and_planner_exception_stop_the_robot(ctx):
    world = World(ctx, "empty", node_params={"people_timeout": 0.5})
    try:
        world.send_goal((20.0, 0.0))
        assert world.spin_until(lambda: world.robot.base.v > 0.2, sim_timeout=5.0)
        world.crowd.destroy_timer(next(iter(world.crowd.timers)))
        assert world.spin_until(lambda: world.robot.base.v == 0.0, sim_timeout=2.0)
        assert any("people data" in v.get("reason", "") for _, v in world.status)

        class Broken:
            def step(self, observation):
                raise RuntimeError("solver exploded")

        world.crowd.create_timer(0.1, world.crowd._tick)
        good, world.node.planner = world.node.planner, Broken()
        world.spin_until(lambda: False, sim_timeout=1.0)
        assert world.robot.base.v == 0.0
        assert any("solver exploded" in v.get("reason", "") for _, v in world.status)
        world.node.planner = good
        assert world.spin_until(lambda: world.robot.base.v > 0.1, sim_timeout=3.0)
    finally:
        world.close()


def test_emergency_stop_latches_until_cleared(ctx):
    world = World(ctx, "empty")
    try:
        world.send_goal((20.0, 0.0))
        assert world.spin_until(lambda: world.robot.base.v > 0.2, sim_timeout=5.0)
        world.estop_pub.publish(Bool(data=True))
        assert world.spin_until(lambda: world.node._estop.latched, sim_timeout=1.0)
        t_latch = world.robot.sim_time
        assert world.spin_until(lambda: world.robot.base.v == 0.0, sim_timeout=0.2)
        world.spin_until(lambda: False, sim_timeout=2.0)       # no further e-stop messages
        later = [(v, w) for t, v, w in world.robot.commands if t > t_latch + 0.1]
        # it keeps publishing, and only zeros (38 commands at 20 Hz on an idle machine; on a
        # loaded one the node's timer runs late against the simulated clock: 26 seen)
        assert len(later) >= 10 and all(c == (0.0, 0.0) for c in later)
        world.estop_pub.publish(Bool(data=False))
        assert world.spin_until(lambda: world.robot.base.v > 0.1, sim_timeout=3.0)
    finally:
        world.close()


def test_shutdown_publishes_zero(ctx):
    world = World(ctx, "empty")
    try:
        world.send_goal((20.0, 0.0))
        assert world.spin_until(lambda: world.robot.base.v > 0.2, sim_timeout=5.0)
        world.node.stop_robot("shutdown", timeout=0.2)
        assert world.spin_until(lambda: world.robot.base.v == 0.0, sim_timeout=0.5)
        assert world.robot.commands[-1][1:] == (0.0, 0.0)
    finally:
        world.close()


def test_bad_parameter_refuses_to_start_and_names_it(ctx):
    from comet_opt_ros.settings import SettingsError

    with pytest.raises(SettingsError, match=r"^comet\.gamma:"):
        CometPlannerNode(context=ctx, parameter_overrides=[Parameter("comet.gamma", value=-1.0)])
    with pytest.raises(SettingsError, match=r"^planner:"):
        CometPlannerNode(context=ctx, parameter_overrides=[Parameter("planner", value="rrt")])


def test_a_duplicated_pose_does_not_stop_the_robot(ctx):
    """Two detections of one standing person (one pose twice in every message) are one person:
    the robot drives past and reaches its goal (before, every command was zero: the planner
    refused two people at one spot)."""
    world = World(ctx, "empty", node_params=_config("turtlebot4"), crowd_params={
        "scenario": "", "positions": [1.5, 1.0, 1.5, 1.0, 2.5, -1.2],
        "velocities": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]})
    try:
        world.send_goal()
        assert world.spin_until(lambda: world.node._goal is None, sim_timeout=30.0), \
            f"the robot did not reach the goal: {world.status[-1:]}"
        assert _at_goal(world)
        assert max(v for _, v, _ in world.robot.commands) > 0.2
        assert not any("planner raised" in v.get("reason", "") for _, v in world.status)
        assert any("duplicates merged" in v.get("people_dropped", "") for _, v in world.status)
        assert all(v.get("people") in ("0", "2") for _, v in world.status)
    finally:
        world.close()


def _planner_command() -> list[str]:
    exe = Path(sys.executable).with_name("comet_planner")
    if exe.exists() or shutil.which("comet_planner"):
        return [str(exe) if exe.exists() else shutil.which("comet_planner")]
    return [sys.executable, "-m", "comet_opt_ros.planner_node"]


@pytest.mark.parametrize("env, message", [
    ({"COMET_OPT_KERNELS": "nmupy"}, "COMET_OPT_KERNELS: must be one of compiled, numpy"),
    ({}, "robot_profile: unknown profile 'turtlebot9'"),
])
def test_node_refuses_bad_settings_with_exit_2(ros_env, env, message):
    """A mistyped setting (a parameter, or the kernels' environment variable) ends the node at
    start with exit 2 and one line that names it; it never drives."""
    cmd = _planner_command()
    if not env:
        cmd += ["--ros-args", "-p", "robot_profile:=turtlebot9"]
    proc = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"{NODE_NAME}: invalid parameter: " in proc.stderr and message in proc.stderr


def test_node_runs_as_a_separate_process(ctx, ros_env):
    """``comet_planner`` (the ros2-run entry point) in its own process, config/turtlebot4.yaml.

    The clock runs at real time here: a node in another process cannot keep up with a clock
    ten times faster than the wall whenever the machine is busy (the other xdist worker, the
    node's own start), and every wall hiccup of 0.1 s was a second of simulated driving
    without a command; it overshot the goal (0.4-0.5 m) in loaded runs of ``make test``."""
    world = World(ctx, "empty", planner_node=False, wall_period=0.04)
    cmd = _planner_command() + [
        "--ros-args", "--params-file", str(ROS_DIR / "config" / "turtlebot4.yaml"),
        "-p", "use_sim_time:=true", "-p", "cmd_topic:=/cmd_vel"]
    env = dict(os.environ)           # carries ROS_DOMAIN_ID and the LOCALHOST range
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        world.send_goal((2.0, 0.0))
        arrived = lambda: _at_goal(world, 0.35, (2.0, 0.0)) and world.robot.base.v == 0.0  # noqa: E731
        assert world.spin_until(arrived, sim_timeout=30.0, wall_timeout=40.0), \
            f"did not reach the goal: robot at {world.robot.base}, last commands " \
            f"{world.robot.commands[-3:]}"
        _assert_within_limits(world.commands())
        world.send_goal((2.0, 3.0))
        assert world.spin_until(lambda: world.robot.base.v > 0.1, sim_timeout=10.0)
        proc.send_signal(signal.SIGINT)
        assert world.spin_until(lambda: proc.poll() is not None, sim_timeout=60.0,
                                wall_timeout=10.0)
        world.spin_until(lambda: False, sim_timeout=0.3, wall_timeout=1.0)
        assert proc.returncode == 0
        assert world.robot.commands[-1][1:] == (0.0, 0.0)
        assert world.robot.base.v == 0.0
    finally:
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate(timeout=5)[0].decode(errors="replace")
        world.close()
    assert "dwa-comet on turtlebot4" in out
    assert "kernels compiled, loaded in" in out        # before the first tick (docs/ros.md)


_FLOODER = """
import sys, time
import rclpy
from geometry_msgs.msg import PoseArray
data = open(sys.argv[1], "rb").read()
rclpy.init()
node = rclpy.create_node("flooder")
pub = node.create_publisher(PoseArray, "people", 10)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    pub.publish(data)
    time.sleep(0.1)
node.destroy_node()
rclpy.try_shutdown()
"""


def _flood_message(n: int, seed: int = 0) -> bytes:
    """A serialized, unstamped PoseArray of ``n`` people scattered over 200 m x 200 m, a few
    of them beside the robot's way; built once, so publishing it costs no Python objects."""
    from rclpy.serialization import serialize_message

    from comet_opt_ros.conversions import pose_array_from_positions

    rng = np.random.default_rng(seed)
    P = rng.uniform(-100.0, 100.0, (n, 2))
    k = min(n, 12)
    P[:k] = rng.uniform([2.0, 1.2], [12.0, 3.0], (k, 2))
    return serialize_message(pose_array_from_positions(0.0, P))   # stamp 0: receipt time


def test_separate_node_never_blocks_on_a_10000_pose_flood(ctx, ros_env, tmp_path):
    """10,000-pose messages at 10 Hz from another process, with an e-stop in the middle
    (issue 13): commands keep coming (no gap over 0.5 s), the e-stop gives a zero within
    0.3 s, SIGINT ends the node within 2 s. Wall time throughout (no sim clock); the node, the
    flood and this test (fake robot, e-stop) are three processes."""
    import threading

    from geometry_msgs.msg import PoseArray, TwistStamped

    robot = FakeTurtleBot(context=ctx, parameter_overrides=_p(rate=50.0, cmd_topic="/cmd_vel"))
    tester = rclpy.create_node("flood_tester", context=ctx)
    goal_pub = tester.create_publisher(PoseStamped, "goal_pose", 10)
    estop_pub = tester.create_publisher(Bool, "emergency_stop", 10)
    people_pub = tester.create_publisher(PoseArray, "people", 10)
    received: list[tuple[float, float, float]] = []            # (monotonic, v, omega)
    status: list[tuple[float, dict]] = []
    tester.create_subscription(
        TwistStamped, "/cmd_vel",
        lambda m: received.append((time.monotonic(), m.twist.linear.x, m.twist.angular.z)), 50)
    tester.create_subscription(
        DiagnosticArray, "diagnostics",
        lambda m: status.append((time.monotonic(),
                                 {kv.key: kv.value for kv in m.status[0].values})), 50)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(robot)
    executor.add_node(tester)
    done = threading.Event()

    def spin() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.01)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    small = _flood_message(3)
    flood_file = tmp_path / "flood.cdr"
    flood_file.write_bytes(_flood_message(10_000))
    env = dict(os.environ)           # carries ROS_DOMAIN_ID and the LOCALHOST range
    node = subprocess.Popen(_planner_command() + [
        "--ros-args", "--params-file", str(ROS_DIR / "config" / "turtlebot4.yaml"),
        "-p", "cmd_topic:=/cmd_vel"], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT)
    flooder = None
    try:
        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.pose.position.x = 50.0
        end = time.monotonic() + 90.0        # start-up (a fresh numba cache compiles ~25 s)
        while time.monotonic() < end and not any(v > 0.1 for _, v, _ in received):
            goal_pub.publish(goal)
            people_pub.publish(small)
            time.sleep(0.1)
        assert any(v > 0.1 for _, v, _ in received), "the node never drove"
        # the flood takes over from here (this publisher stays silent)
        flooder = subprocess.Popen([sys.executable, "-c", _FLOODER, str(flood_file), "30"],
                                   env=env)

        def flooded() -> list[tuple[float, dict]]:
            return [(t, s) for t, s in status if s.get("people_received") == "10000"]

        end = time.monotonic() + 30.0
        while time.monotonic() < end and not flooded():
            time.sleep(0.05)
        assert flooded(), f"the flood never reached the node: {status[-1:]}"
        t_flood = flooded()[0][0]
        time.sleep(1.5)
        estop_pub.publish(Bool(data=True))
        t_estop = time.monotonic()
        time.sleep(1.5)
        t_sigint = time.monotonic()
        node.send_signal(signal.SIGINT)
        node.wait(timeout=10)
        t_exit = time.monotonic()
    finally:
        for proc in (node, flooder):
            if proc is not None and proc.poll() is None:
                proc.kill()
        out = node.communicate(timeout=5)[0].decode(errors="replace")
        if flooder is not None:
            flooder.wait(timeout=5)
        done.set()
        spinner.join(timeout=2)
        executor.shutdown()
        robot.destroy_node()
        tester.destroy_node()
    times = np.array([t for t, _, _ in received if t_flood <= t <= t_sigint])
    gaps = np.diff(np.concatenate([[t_flood], times, [t_sigint]]))
    after = [(t, v, w) for t, v, w in received if t >= t_estop]
    zero = next((t for t, v, w in after if (v, w) == (0.0, 0.0)), math.inf)
    print(f"flood: {len(times)} commands in {t_sigint - t_flood:.1f} s, largest gap "
          f"{gaps.max():.3f} s, zero {zero - t_estop:.3f} s after the e-stop, exit "
          f"{t_exit - t_sigint:.2f} s after SIGINT")
    assert node.returncode == 0, out
    assert t_exit - t_sigint <= 2.0, f"exit took {t_exit - t_sigint:.2f} s"
    assert len(times) > 20
    assert gaps.max() <= 0.5, f"a command gap of {gaps.max():.2f} s"
    assert zero - t_estop <= 0.3, f"zero {zero - t_estop:.2f} s after the e-stop"
    assert all((v, w) == (0.0, 0.0) for t, v, w in after if t >= zero)
    # before the e-stop the node kept driving among the bounded crowd, and said what it dropped
    assert any(v > 0.0 for t, v, _ in received if t_flood <= t < t_estop)
    assert all(int(s["people"]) <= 64 for _, s in flooded())
    assert "beyond range" in flooded()[-1][1]["people_dropped"]
