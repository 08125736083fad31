"""The ``comet_planner`` node: CoMet-steered velocity commands for a TurtleBot, with safety.

Subscribes
    ``odom`` (nav_msgs/Odometry), ``goal_pose`` (geometry_msgs/PoseStamped, in the odometry
    frame), ``people`` (geometry_msgs/PoseArray, ids and velocities by
    :mod:`comet_opt_ros.tracking`) or the RGB-D topics (``people_source: rgbd``), and
    ``emergency_stop`` (std_msgs/Bool, latching).
Publishes
    the command on ``cmd_topic`` as Twist or TwistStamped at ``rate`` Hz while a goal is
    active, ``comet/markers`` (visualization_msgs/MarkerArray: groups coloured by cohesion
    level, PFZs, CoMet target, predicted path) and ``diagnostics``
    (diagnostic_msgs/DiagnosticArray: state, mode, planner, solver, solve time, why stopped).

Each control step (the ``rate`` timer, or each odometry message with ``trigger: odometry``):

1. emergency stop latched -> zero;
2. no active goal -> one zero on becoming idle, then silence (teleop may drive);
3. the watchdog finds odometry or people older than their timeouts -> zero, and says why;
4. goal within ``goal_tolerance`` -> brake within the limits, then idle;
5. otherwise the planner's command (``comet_opt.planners``: DWA+CoMet or MPC+CoMet), through
   :func:`comet_opt_ros.safety.limit_command`; a planner exception -> zero and the reason.

Stop commands (cases 1, 3, 5's exception and shutdown) are exactly zero (``docs/ros.md``).
"""

from __future__ import annotations

import signal
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from comet_opt.core.types import Person, RobotState
from comet_opt.markers import command_arc

from .conversions import (
    goal_from_pose,
    make_twist,
    odometry_to_state,
    positions_from_pose_array,
    scene_markers,
    status_array,
    time_to_seconds,
)
from .safety import EmergencyStopLatch, Watchdog, limit_command
from .settings import NODE_NAME, PlannerNodeSettings, SettingsError, declared_defaults
from .tracking import PoseArrayTracker

__all__ = ["CometPlannerNode", "build_planner", "predict_path", "main"]


def build_planner(settings: PlannerNodeSettings):
    """The library planner named by ``settings.planner``; errors name the parameter."""
    import dataclasses

    from comet_opt.planners import PlannerContext, make_planner, planner_options
    from comet_opt.solvers import available_solvers

    solvers = available_solvers()
    if settings.solver not in solvers:
        raise SettingsError(f"solver: {settings.solver!r} is not available; available: "
                            f"{', '.join(solvers)}")
    # The node's parameters mapped onto the planner's options (one set of defaults): people
    # from a PoseArray carry no groups (classified, SPEC §2); the RGB-D pipeline tracks them.
    node_options = {"grouping": "auto" if settings.people_source == "rgbd" else "perceived",
                    "solver": settings.solver, "max_deviation": settings.max_deviation}
    try:
        cls = planner_options(settings.planner)
    except KeyError as exc:
        raise SettingsError(f"planner: {exc.args[0] if exc.args else exc}") from None
    names = {f.name for f in dataclasses.fields(cls)} if cls is not None else set()
    ctx = PlannerContext(settings.profile, settings.period, settings.comet,
                         settings.person_radius,
                         options={k: v for k, v in node_options.items() if k in names})
    try:
        return make_planner(settings.planner, ctx)
    except KeyError as exc:
        raise SettingsError(f"planner: {exc.args[0] if exc.args else exc}") from None
    except ImportError as exc:
        raise SettingsError(f"planner: {settings.planner!r} cannot be loaded here ({exc})") \
            from None
    except ValueError as exc:
        raise SettingsError(f"planner: {exc}") from None


#: The arc of a constant command (for RViz); the builder's, kept under its old name.
predict_path = command_arc


class CometPlannerNode(Node):
    """The ``comet_planner`` node (module docstring). Raises SettingsError on bad parameters."""

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: Sequence[Parameter] | None = None,
                 cli_args: list[str] | None = None, node_name: str = NODE_NAME) -> None:
        super().__init__(node_name, context=context, cli_args=cli_args,
                         parameter_overrides=list(parameter_overrides or []),
                         automatically_declare_parameters_from_overrides=True)
        for name, default in declared_defaults().items():
            if not self.has_parameter(name):
                self.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        values = {n: self.get_parameter(n).value
                  for n in self.list_parameters([], 0).names}
        self.settings = PlannerNodeSettings.from_parameters(values)
        self.planner = build_planner(self.settings)
        s = self.settings
        self._watchdog = Watchdog(s.odom_timeout,
                                  None if s.people_source == "none" else s.people_timeout)
        self._estop = EmergencyStopLatch()
        self._tracker = PoseArrayTracker(s.tracker)
        self._odom = None
        self._odom_rx: float | None = None
        self._odom_rx_wall: float | None = None
        self._goal: np.ndarray | None = None
        self._people: list[Person] = []
        self._groups = None                  # tracked groups (RGB-D pipeline), else unknown
        self._people_rx: float | None = None
        self._people_stamp = 0.0
        self._last_cmd = (0.0, 0.0)
        self._last_step = -1.0
        self._idle_announced = False
        self._reason = ""
        self.latencies: list[float] = []     # odometry receipt -> command publish (s, wall)

        cmd_type = TwistStamped if s.cmd_stamped else Twist
        self._cmd_pub = self.create_publisher(cmd_type, s.cmd_topic, 10)
        self._marker_pub = self.create_publisher(MarkerArray, s.topics["markers_topic"], 1)
        self._status_pub = self.create_publisher(DiagnosticArray, s.topics["status_topic"], 10)
        self.create_subscription(Odometry, s.topics["odom_topic"], self._on_odom,
                                 qos_profile_sensor_data)
        self.create_subscription(PoseStamped, s.topics["goal_topic"], self._on_goal, 10)
        # Reliable and volatile: compatible with reliable publishers of either durability.
        estop_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(Bool, s.topics["estop_topic"], self._on_estop, estop_qos)
        if s.people_source == "pose_array":
            self.create_subscription(PoseArray, s.topics["people_topic"], self._on_people, 10)
        elif s.people_source == "rgbd":
            from .rgbd import RGBDPeople

            self._rgbd = RGBDPeople(self, s.topics, self._set_people)
        self._timer = self.create_timer(s.period, self._on_timer)
        self.get_logger().info(
            f"{s.planner} on {s.profile.name}: {s.cmd_topic} "
            f"({'TwistStamped' if s.cmd_stamped else 'Twist'}) at {s.rate:g} Hz, "
            f"|v| <= {s.limits.max_v:g} m/s, |omega| <= {s.limits.max_omega:g} rad/s")

    # -- inputs ---------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, msg: Odometry) -> None:
        try:
            self._odom = odometry_to_state(msg)
        except ValueError as exc:
            self.get_logger().warning(f"odometry ignored: {exc}", throttle_duration_sec=2.0)
            return
        self._odom_rx = self._now()
        self._odom_rx_wall = time.perf_counter()
        # one command per period slot, from the first odometry message in the slot
        if self.settings.trigger == "odometry" and \
                int(self._odom_rx / self.settings.period) != \
                int(self._last_step / self.settings.period):
            self.control_step()

    def _on_goal(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        if frame not in ("", self.settings.frame_id):
            self.get_logger().error(f"goal_pose ignored: frame {frame!r} is not "
                                    f"{self.settings.frame_id!r} (no tf2 in this node)")
            return
        try:
            self._goal = goal_from_pose(msg)
        except ValueError as exc:
            self.get_logger().error(f"goal_pose ignored: {exc}")
            return
        self._idle_announced = False
        self.get_logger().info(f"new goal ({self._goal[0]:.2f}, {self._goal[1]:.2f})")

    def _on_estop(self, msg: Bool) -> None:
        if self._estop.update(msg.data):
            if self._estop.latched:
                self.get_logger().warning("emergency stop latched")
                self._publish_stop("emergency stop latched")
            else:
                self.get_logger().info("emergency stop cleared")

    def _on_people(self, msg: PoseArray) -> None:
        frame = msg.header.frame_id
        if frame not in ("", self.settings.frame_id):
            self.get_logger().error(f"people ignored: frame {frame!r} is not "
                                    f"{self.settings.frame_id!r}", throttle_duration_sec=2.0)
            return
        stamp = time_to_seconds(msg.header.stamp)
        now = self._now()
        if stamp == 0.0:
            stamp = now
        try:
            people = self._tracker.step(stamp, positions_from_pose_array(msg))
        except ValueError as exc:
            self.get_logger().warning(f"people tracker reset: {exc}")
            self._tracker.reset()
            people = self._tracker.step(stamp, positions_from_pose_array(msg))
        self._set_people(people, stamp)

    def _set_people(self, people: list[Person], stamp: float, groups=None) -> None:
        self._people = people
        self._groups = groups
        self._people_stamp = stamp
        self._people_rx = self._now()

    # -- control --------------------------------------------------------------------------
    def _on_timer(self) -> None:
        if self.settings.trigger == "timer" or \
                self._now() - self._last_step > 1.5 * self.settings.period:
            self.control_step()

    def _publish(self, v: float, omega: float) -> None:
        msg = make_twist(v, omega, self.settings.cmd_stamped, self._now(),
                         self.settings.cmd_frame_id)
        self._cmd_pub.publish(msg)
        self._last_cmd = (v, omega)
        if self._odom_rx_wall is not None:
            self.latencies.append(time.perf_counter() - self._odom_rx_wall)

    def _publish_stop(self, reason: str) -> None:
        self._publish(0.0, 0.0)
        self._reason = reason

    def _status(self, level: str, message: str, values: Mapping[str, Any]) -> None:
        if self._status_pub.get_subscription_count() == 0:
            return
        base = {"planner": self.settings.planner, "solver": self.settings.solver,
                "profile": self.settings.profile.name, "v": self._last_cmd[0],
                "omega": self._last_cmd[1], "people": len(self._people),
                "estop": self._estop.latched}
        base.update(values)
        self._status_pub.publish(status_array(self._now(), f"{NODE_NAME}: planner", level,
                                              message, base))

    def _people_now(self, now: float) -> tuple[Person, ...]:
        """People moved to ``now`` with their walking vectors (constant velocity)."""
        dt = min(max(now - self._people_stamp, 0.0), self.settings.people_timeout)
        return tuple(Person(p.id, p.position + p.velocity * dt, p.velocity, p.face, p.radius)
                     for p in self._people)

    def control_step(self) -> None:
        """One control step (module docstring); publishes at most one command."""
        s = self.settings
        now = self._now()
        self._last_step = now
        if self._estop.latched:
            self._publish_stop("emergency stop latched")
            self._status("error", "stopped: emergency stop latched (publish false on "
                         f"{s.topics['estop_topic']} to clear)", {"state": "estop"})
            return
        if self._goal is None:
            if not self._idle_announced:
                self._publish(0.0, 0.0)
                self._idle_announced = True
            self._status("ok", "idle: no goal", {"state": "idle"})
            return
        reason = self._watchdog.reason(now, self._odom_rx, self._people_rx)
        if reason:
            if reason != self._reason:
                self.get_logger().warning(f"stopping: {reason}")
            self._publish_stop(reason)
            self._status("warn", f"stopped: {reason}", {"state": "stopped", "reason": reason})
            return
        if self._reason:
            self.get_logger().info(f"resuming ({self._reason} cleared)")
            self._reason = ""
        odom = self._odom
        to_goal = float(np.hypot(*(self._goal - odom.position)))
        if to_goal <= s.goal_tolerance:
            lim = limit_command(0.0, 0.0, self._last_cmd, s.profile, s.period, s.allow_reverse)
            self._publish(lim.v, lim.omega)
            if lim.v == 0.0 and lim.omega == 0.0:
                self.get_logger().info(f"goal reached ({to_goal:.2f} m)")
                self._goal = None
                self._idle_announced = True
            self._status("ok", "goal reached", {"state": "arrived", "to_goal": to_goal})
            return
        from comet_opt.planners import Observation

        h = odom.heading
        v0, w0 = self._last_cmd
        people = self._people_now(now)
        obs = Observation(now, odom.position, h, v0, w0, self._goal, people, self._groups,
                          dt=s.period)
        t0 = time.perf_counter()
        try:
            cmd = self.planner.step(obs)
            v, omega, mode = float(cmd.v), float(cmd.omega), str(cmd.mode)
        except Exception as exc:  # noqa: BLE001 - any planner failure must stop the robot
            why = f"planner raised {type(exc).__name__}: {exc}"
            self.get_logger().error(f"stopping: {why}\n{traceback.format_exc(limit=3)}",
                                    throttle_duration_sec=1.0)
            self._publish_stop(why)
            self._status("error", f"stopped: {why}", {"state": "stopped", "reason": why})
            return
        solve_time = time.perf_counter() - t0
        lim = limit_command(v, omega, self._last_cmd, s.profile, s.period, s.allow_reverse)
        self._publish(lim.v, lim.omega)
        if self._marker_pub.get_subscription_count() > 0:
            self._markers(obs.robot, lim.v, lim.omega, now)
        level = "ok" if getattr(cmd, "admissible", True) else "warn"
        self._status(level, f"driving: {mode}", {
            "state": "driving", "mode": mode, "phi": float(getattr(cmd, "phi", 0.0)),
            "solve_time_ms": 1e3 * solve_time, "clipped": lim.clipped, "to_goal": to_goal,
            "latency_ms": 1e3 * (time.perf_counter() - self._odom_rx_wall)})

    def _markers(self, robot: RobotState, v: float, omega: float, now: float) -> None:
        """Markers of the scene plan the planner acted on this step (never recomputed, so
        markers and command agree; None for planners without a deviation layer)."""
        scene = getattr(self.planner, "scene", None)
        path = predict_path(robot.position[0], robot.position[1], robot.heading, v, omega)
        self._marker_pub.publish(scene_markers(scene, path, self.settings.frame_id, now,
                                               method=getattr(self.planner, "method", "comet")))

    def stop_robot(self, reason: str = "shutdown", timeout: float = 0.5) -> None:
        """Publish a zero command and wait (up to ``timeout`` s) until subscribers have it."""
        self._publish_stop(reason)
        self._status("warn", f"stopped: {reason}", {"state": "stopped", "reason": reason})
        try:
            self._cmd_pub.wait_for_all_acked(Duration(seconds=timeout))
        except Exception:  # noqa: BLE001 - best effort during shutdown
            pass


def main(args: list[str] | None = None) -> int:
    """``ros2 run comet_opt_ros comet_planner [--ros-args ...]``; clean shutdown sends zero.

    SIGINT and SIGTERM end the spin loop; the node then publishes a zero command before the
    context shuts down (rclpy's own handlers would shut the context first).
    """
    rclpy.init(args=sys.argv if args is None else args,
               signal_handler_options=SignalHandlerOptions.NO)
    stopping: list[int] = []

    def request_stop(signum, _frame) -> None:
        stopping.append(signum)

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    try:
        node = CometPlannerNode()
    except SettingsError as exc:
        print(f"{NODE_NAME}: invalid parameter: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stopping:
            executor.spin_once(timeout_sec=0.05)
    finally:
        node.stop_robot("shutdown")
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
