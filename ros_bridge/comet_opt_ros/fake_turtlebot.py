"""A fake TurtleBot: integrates the unicycle from the velocity commands, publishes odometry.

The base tracks each command exactly (an ideal velocity controller) and integrates the exact
constant-twist arc over each step, so what the tests measure is the planner node, not a motor
model. With ``publish_clock: true`` the robot is also the simulation clock: every
``wall_period`` seconds of wall time it advances ``/clock`` by ``1 / rate`` seconds, so a run
can go faster than real time while every node with ``use_sim_time: true`` sees consistent
time (Gazebo's role in a real setup).

Parameters: ``rate`` (Hz of simulated odometry), ``publish_clock``, ``wall_period`` (s),
``x``, ``y``, ``theta`` (start pose), ``cmd_topic``, ``cmd_type`` (Twist or TwistStamped),
``odom_topic``, ``frame_id``, ``child_frame_id``, ``cmd_timeout`` (s; 0 disables the
base's own command timeout, the Kobuki's is 0.6 s).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock

from .conversions import seconds_to_time, state_to_odometry, twist_values
from .spin import spin_node

__all__ = ["UnicycleBase", "FakeTurtleBot", "main"]


@dataclass
class UnicycleBase:
    """The robot's pose and the command it is executing; ``step`` integrates exactly."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    history: list[tuple[float, float, float, float]] = field(default_factory=list, repr=False)

    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds on the arc of the constant ``(v, omega)``."""
        v, w, th = self.v, self.omega, self.theta
        if abs(w) < 1e-9:
            self.x += v * dt * math.cos(th)
            self.y += v * dt * math.sin(th)
        else:
            self.x += v / w * (math.sin(th + w * dt) - math.sin(th))
            self.y -= v / w * (math.cos(th + w * dt) - math.cos(th))
        self.theta = math.atan2(math.sin(th + w * dt), math.cos(th + w * dt))


class FakeTurtleBot(Node):
    """The fake robot node (module docstring). ``commands`` records ``(t, v, omega)``."""

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None,
                 cli_args: list[str] | None = None, node_name: str = "fake_turtlebot") -> None:
        super().__init__(node_name, context=context, cli_args=cli_args,
                         parameter_overrides=parameter_overrides or [])
        p = {name: self.declare_parameter(name, default).value for name, default in (
            ("rate", 50.0), ("publish_clock", False), ("wall_period", 0.02), ("x", 0.0),
            ("y", 0.0), ("theta", 0.0), ("cmd_topic", "/cmd_vel"),
            ("cmd_type", "TwistStamped"), ("odom_topic", "odom"), ("frame_id", "odom"),
            ("child_frame_id", "base_link"), ("cmd_timeout", 0.0))}
        if p["cmd_type"] not in ("Twist", "TwistStamped"):
            raise ValueError(f"cmd_type: must be Twist or TwistStamped, got {p['cmd_type']!r}")
        if not p["rate"] > 0 or not p["wall_period"] > 0:
            raise ValueError("rate, wall_period: must be > 0")
        self.p = p
        self.base = UnicycleBase(p["x"], p["y"], p["theta"])
        self.commands: list[tuple[float, float, float]] = []
        self.publishing_odometry = True
        self.dt = 1.0 / p["rate"]
        self.sim_time = 0.0
        self._last_cmd_time = 0.0
        self._last_t: float | None = None
        msg_type = TwistStamped if p["cmd_type"] == "TwistStamped" else Twist
        self._cmd_sub = self.create_subscription(msg_type, p["cmd_topic"], self._on_cmd, 10)
        self._odom_pub = self.create_publisher(Odometry, p["odom_topic"],
                                               qos_profile_sensor_data)
        self._clock_pub = None
        if p["publish_clock"]:
            self._clock_pub = self.create_publisher(Clock, "/clock", 10)
            self.create_timer(p["wall_period"], self._tick)
        else:
            self.create_timer(self.dt, self._tick)

    def now(self) -> float:
        """The simulated time (with ``publish_clock``) or the node's clock (s)."""
        if self._clock_pub is not None:
            return self.sim_time
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_cmd(self, msg) -> None:
        v, w = twist_values(msg)
        self.base.v, self.base.omega = v, w
        t = self.now()
        self._last_cmd_time = t
        self.commands.append((t, v, w))

    def _take_pending_commands(self) -> None:
        """Commands that arrived since the last step act from now, before this step: a base
        applies a command when it arrives, but an executor may run this timer before the
        command's callback (then a clock step would pass unseen in the record)."""
        sub = self._cmd_sub
        with sub.handle:
            while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                self._on_cmd(got[0])

    def _tick(self) -> None:
        self._take_pending_commands()
        if self._clock_pub is not None:
            dt = self.dt
            self.sim_time += dt
            self._clock_pub.publish(Clock(clock=seconds_to_time(self.sim_time)))
        else:
            t = self.now()
            dt = 0.0 if self._last_t is None else t - self._last_t
            self._last_t = t
        t = self.now()
        timeout = self.p["cmd_timeout"]
        if timeout > 0 and t - self._last_cmd_time > timeout:
            self.base.v = self.base.omega = 0.0
        self.base.step(dt)
        self.base.history.append((t, self.base.x, self.base.y, self.base.theta))
        if self.publishing_odometry:
            b = self.base
            self._odom_pub.publish(state_to_odometry(t, b.x, b.y, b.theta, b.v, b.omega,
                                                     self.p["frame_id"],
                                                     self.p["child_frame_id"]))


def main(args: list[str] | None = None) -> int:
    """``ros2 run comet_opt_ros fake_turtlebot [--ros-args -p publish_clock:=true ...]``."""
    return spin_node(FakeTurtleBot, args)


if __name__ == "__main__":
    sys.exit(main())
