"""comet_planner on a ROS 2 graph: latency from odometry in to command out, and command rate.

Wall-clock runs (no sim time) of the node against the fake TurtleBot (odometry at 50 Hz) and
the fake crowd (``low_cohesion``: 8 people, 10 Hz), in the same process (one executor) and
with the node as a separate process (the ``comet_planner`` entry point). Per configuration:

- ``e2e_ms``: command receipt at the robot minus the publish time of the robot's latest
  odometry message (end to end through DDS; with ``trigger=timer`` it includes the wait for
  the next timer tick, on average half a period);
- ``node_ms``: inside the node, odometry receipt to command publish (its ``latency_ms``
  diagnostic), i.e. conversion + CoMet + DWA + limits + publish;
- ``rate_hz``: commands received per second, against the configured ``rate``.

Network rule: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a random ``ROS_DOMAIN_ID``.

    python benchmarks/bench_ros.py [--seconds 3] [--json] [--out FILE] [--long]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randrange(1, 101))
os.environ.pop("ROS_STATIC_PEERS", None)

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from comet_opt_ros.fake_crowd import FakeCrowd  # noqa: E402
from comet_opt_ros.fake_turtlebot import FakeTurtleBot  # noqa: E402
from comet_opt_ros.planner_node import CometPlannerNode  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "ros_bridge" / "config" / "turtlebot4.yaml"


def _params(**kw) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in kw.items()]


def run(process: str, trigger: str, rate: float, seconds: float) -> dict:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    robot = FakeTurtleBot(context=ctx, parameter_overrides=_params(
        rate=50.0, cmd_topic="/cmd_vel", cmd_type="TwistStamped"))
    crowd = FakeCrowd(context=ctx, parameter_overrides=_params(scenario="low_cohesion"))
    probe = rclpy.create_node("bench_probe", context=ctx)
    odom_sent: list[float] = []
    e2e: list[float] = []
    node_ms: list[float] = []
    received: list[float] = []
    orig_tick = robot._tick

    def tick() -> None:
        orig_tick()
        odom_sent.append(time.perf_counter())

    robot._tick = tick
    robot.destroy_timer(next(iter(robot.timers)))
    robot.create_timer(1.0 / 50.0, tick)

    def on_cmd(msg: TwistStamped) -> None:
        now = time.perf_counter()
        received.append(now)
        if odom_sent:
            e2e.append(now - odom_sent[-1])

    def on_status(msg: DiagnosticArray) -> None:
        vals = {kv.key: kv.value for kv in msg.status[0].values}
        if vals.get("state") == "driving" and vals.get("latency_ms"):
            node_ms.append(float(vals["latency_ms"]))

    probe.create_subscription(TwistStamped, "/cmd_vel", on_cmd, 50)
    probe.create_subscription(DiagnosticArray, "diagnostics", on_status, 50)
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 10)
    nodes = [robot, crowd, probe]
    proc = None
    if process == "same":
        node = CometPlannerNode(context=ctx, parameter_overrides=_params(
            robot_profile="turtlebot4", cmd_topic="/cmd_vel", trigger=trigger, rate=rate,
            **{"comet.inflation": 0.9, "comet.sensing_x_min": 0.0}))
        nodes.append(node)
    else:
        exe = shutil.which("comet_planner") or str(Path(sys.executable).with_name(
            "comet_planner"))
        cmd = [exe] if Path(exe).exists() else [sys.executable, "-m",
                                                "comet_opt_ros.planner_node"]
        proc = subprocess.Popen(cmd + ["--ros-args", "--params-file", str(CONFIG), "-p",
                                       "cmd_topic:=/cmd_vel", "-p", f"trigger:={trigger}",
                                       "-p", f"rate:={rate}"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x = 6.0
    t_goal = 0.0
    deadline = time.monotonic() + 30.0
    while robot.base.v <= 0.0 and time.monotonic() < deadline:      # wait for the node
        if time.monotonic() - t_goal > 0.5:
            goal_pub.publish(goal)
            t_goal = time.monotonic()
        ex.spin_once(timeout_sec=0.01)
    e2e.clear()
    node_ms.clear()
    received.clear()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        ex.spin_once(timeout_sec=0.01)
    duration = time.perf_counter() - t0
    if proc is not None:
        proc.terminate()
        proc.wait(timeout=10)
    ex.shutdown()
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)
    e = 1e3 * np.array(e2e) if e2e else np.array([np.nan])
    n = np.array(node_ms) if node_ms else np.array([np.nan])
    return {"process": process, "trigger": trigger, "rate": rate, "commands": len(received),
            "rate_hz": len(received) / duration,
            "e2e_ms_median": float(np.median(e)), "e2e_ms_p90": float(np.percentile(e, 90)),
            "node_ms_median": float(np.median(n)), "node_ms_p90": float(np.percentile(n, 90))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="measured seconds per row")
    ap.add_argument("--long", action="store_true", help="20 s per row")
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ap.add_argument("--out", type=Path, help="write the rows as JSON to this file")
    args = ap.parse_args(argv)
    seconds = 20.0 if args.long else args.seconds
    rows = [run(p, trig, rate, seconds) for p, trig, rate in (
        ("same", "timer", 20.0), ("same", "odometry", 20.0), ("same", "timer", 50.0),
        ("separate", "timer", 20.0), ("separate", "odometry", 20.0))]
    if args.out:
        tmp = args.out.with_suffix(args.out.suffix + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(args.out)
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"{'process':9} {'trigger':9} {'rate':>5} {'got Hz':>7} {'e2e med':>8} "
          f"{'e2e p90':>8} {'node med':>9} {'node p90':>9}  (ms)")
    for r in rows:
        print(f"{r['process']:9} {r['trigger']:9} {r['rate']:5.0f} {r['rate_hz']:7.1f} "
              f"{r['e2e_ms_median']:8.2f} {r['e2e_ms_p90']:8.2f} {r['node_ms_median']:9.2f} "
              f"{r['node_ms_p90']:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
