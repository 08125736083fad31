"""One graph test on loopback: the node drives the fake TurtleBot, obeys the e-stop, resumes."""

from __future__ import annotations

import time

from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

from comet_opt_ros.fake_crowd import FakeCrowd
from comet_opt_ros.fake_turtlebot import FakeTurtleBot
from comet_opt_ros.planner_node import CometPlannerNode


def _p(**kw) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in kw.items()]


def test_drives_stops_on_the_emergency_stop_and_resumes(ctx):
    robot = FakeTurtleBot(context=ctx, parameter_overrides=_p(
        publish_clock=True, rate=25.0, wall_period=0.004, cmd_topic="/cmd_vel"))
    crowd = FakeCrowd(context=ctx, parameter_overrides=_p(use_sim_time=True,
                                                          scenario="high_cohesion"))
    node = CometPlannerNode(context=ctx, parameter_overrides=_p(
        use_sim_time=True, cmd_topic="/cmd_vel"))
    tester = __import__("rclpy").create_node("tester", context=ctx)
    goal_pub = tester.create_publisher(PoseStamped, "goal_pose", 10)
    estop_pub = tester.create_publisher(Bool, "emergency_stop", 10)
    executor = SingleThreadedExecutor(context=ctx)
    for n in (robot, crowd, node, tester):
        executor.add_node(n)

    def spin_until(cond, sim: float) -> bool:
        end, wall = robot.sim_time + sim, time.monotonic() + 30.0
        while robot.sim_time < end and time.monotonic() < wall:
            executor.spin_once(timeout_sec=0.01)
            if cond():
                return True
        return False

    try:
        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.pose.position.x = 7.0
        assert spin_until(lambda: goal_pub.publish(goal) or robot.base.v > 0.2, 10.0)
        estop_pub.publish(Bool(data=True))
        assert spin_until(lambda: node._estop.latched and robot.base.v == 0.0, 1.0)
        t_latch = robot.sim_time
        spin_until(lambda: False, 1.0)
        later = [(v, w) for t, v, w in robot.commands if t > t_latch + 0.1]
        assert len(later) >= 10 and all(c == (0.0, 0.0) for c in later)
        estop_pub.publish(Bool(data=False))
        assert spin_until(lambda: robot.base.v > 0.1, 3.0)
        assert max(v for _, v, _ in robot.commands) <= node.settings.limits.max_v
    finally:
        executor.shutdown()
        for n in (robot, crowd, node, tester):
            n.destroy_node()
