"""The ``comet_planner`` node: CoMet-steered velocity commands for a TurtleBot, with safety.

Subscribes
    ``odom`` (nav_msgs/Odometry), ``goal_pose`` (geometry_msgs/PoseStamped, in the odometry
    frame), ``people`` (geometry_msgs/PoseArray, ids and velocities by
    :mod:`comet_opt_ros.tracking`) or the RGB-D topics (``people_source: rgbd``), and
    ``emergency_stop`` (std_msgs/Bool, latching).
Publishes
    the command on ``cmd_topic`` as Twist or TwistStamped at ``rate`` Hz while a goal is
    active, ``comet/markers`` (visualization_msgs/MarkerArray from :mod:`comet_opt.markers`:
    groups coloured by cohesion level, zones, the chosen deviation, predicted path) and
    ``diagnostics`` (diagnostic_msgs/DiagnosticArray: state, mode, planner, solver, solve
    time, people kept and dropped, deadline overruns, why stopped).

Each command tick (the ``rate`` timer, or the first odometry message of a period with
``trigger: odometry``):

1. emergency stop latched -> zero;
2. no active goal -> one zero on becoming idle, then silence (teleop may drive);
3. the watchdog finds odometry or people older than their timeouts -> zero, and says why;
4. goal within ``goal_tolerance`` (SPEC §7's success) -> reached: brake within the limits to
   rest (even if that carries the robot out of the tolerance again), then idle;
5. otherwise a plan is requested from the planning thread: the planner's command
   (``comet_opt.planners``: DWA+CoMet or MPC+CoMet), its speed capped by
   :func:`comet_opt_ros.safety.approach_speed` (braking to rest then ends within about half
   the tolerance after entering it), goes out through
   :func:`comet_opt_ros.safety.limit_command` as soon as it is computed; a planner exception
   -> zero and the reason.

**Never blocks** (``docs/ros.md``): the e-stop, the watchdog and the tick run in their own
callback group, run in the spinning thread; people in another, planning in a third, each on a
worker thread of its own (:class:`comet_opt_ros.executor.GroupExecutor`), so planning never
delays a stop. A people message costs O(n) numpy work on its serialized bytes
and is then bounded to ``max_people`` within ``people_range`` (:func:`bound_detections`, with
a diagnostic). **Deadline**: if the plan requested at one tick is not there at the next, that
tick publishes the braking command (toward zero within the limits) and the late plan is
discarded. Between ticks a watchdog check (:data:`WATCH_RATE`) stops the robot as soon as data
go stale; their age counts from receipt, or from the stamp when that is earlier and the clocks
agree (:data:`CLOCK_AGREEMENT`). SIGINT/SIGTERM end the node within about 0.3 s (:func:`main`).

Stop commands (cases 1, 3, 5's exception and shutdown) are exactly zero.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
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
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.context import Context
from rclpy.duration import Duration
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
    pose_array_from_cdr,
    scene_markers,
    status_array,
)
from .executor import GroupExecutor
from .safety import EmergencyStopLatch, Watchdog, approach_speed, limit_command
from .settings import NODE_NAME, PlannerNodeSettings, SettingsError, declared_defaults
from .tracking import BoundedDetections, PoseArrayTracker, bound_detections

__all__ = ["CometPlannerNode", "build_planner", "predict_path", "main", "run", "WATCH_RATE",
           "CLOCK_AGREEMENT", "STOP_CONFIRM", "STOP_REPEAT"]

#: Rate (Hz) of the watchdog check between command ticks (when the command rate is lower).
WATCH_RATE = 50.0
#: Largest difference (s) between a message's stamp and its receipt for the stamp to count.
CLOCK_AGREEMENT = 0.1
#: At shutdown the zero command is confirmed for at most this long (s) ...
STOP_CONFIRM = 0.1
#: ... and published again every this many seconds until acknowledged (:meth:`stop_robot`).
STOP_REPEAT = 0.02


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
    """The ``comet_planner`` node (module docstring). Raises SettingsError on bad parameters.

    Callbacks run in three groups of their own (plus rclpy's default group, which holds the
    ``/clock`` subscription of ``use_sim_time``): ``safety_group`` (odometry, goal, e-stop, the
    command tick, the watchdog check), ``perception_group`` (people) and ``planning_group``
    (the planner step). :func:`main` spins them on
    :class:`~comet_opt_ros.executor.GroupExecutor` (safety inline, perception and planning on
    worker threads); a single-threaded executor also works (the tests spin the node in-process
    beside fake robots), only without the preemption.
    """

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
        self._warm_up()
        s = self.settings
        self._watchdog = Watchdog(s.odom_timeout,
                                  None if s.people_source == "none" else s.people_timeout)
        self._estop = EmergencyStopLatch()
        self._tracker = PoseArrayTracker(s.tracker)
        # One lock for everything a command depends on and for publishing it: a driving
        # command is published only while the e-stop is clear, a goal is active and its plan
        # is the one the last tick asked for.
        self._lock = threading.RLock()
        self._odom = None
        self._odom_rx: float | None = None
        self._odom_rx_wall: float | None = None
        self._goal: np.ndarray | None = None
        self._arriving = False               # inside goal_tolerance once: braking to rest
        #: (people, stamp, groups, receipt time): replaced whole by the perception callback
        self._crowd: tuple[tuple[Person, ...], float, Any, float | None] = ((), 0.0, None, None)
        self._bounded: BoundedDetections | None = None
        self._last_cmd = (0.0, 0.0)
        self._last_step = -1.0
        self._idle_announced = False
        self._reason = ""
        self._stale_kind = ""
        self._stale_logged = 0.0
        self._pending: int | None = None     # the tick whose plan is awaited
        self._pending_wall = 0.0             # when it was asked for (monotonic wall clock)
        self._ticks = 0
        self._overruns = 0
        self._closed = False
        self.latencies: list[float] = []     # odometry receipt -> command publish (s, wall)

        self.safety_group = MutuallyExclusiveCallbackGroup()
        self.perception_group = MutuallyExclusiveCallbackGroup()
        self.planning_group = MutuallyExclusiveCallbackGroup()
        cmd_type = TwistStamped if s.cmd_stamped else Twist
        self._cmd_pub = self.create_publisher(cmd_type, s.cmd_topic, 10)
        self._marker_pub = self.create_publisher(MarkerArray, s.topics["markers_topic"], 1)
        self._status_pub = self.create_publisher(DiagnosticArray, s.topics["status_topic"], 10)
        self.create_subscription(Odometry, s.topics["odom_topic"], self._on_odom,
                                 qos_profile_sensor_data, callback_group=self.safety_group)
        self.create_subscription(PoseStamped, s.topics["goal_topic"], self._on_goal, 10,
                                 callback_group=self.safety_group)
        # Reliable and volatile: compatible with reliable publishers of either durability.
        estop_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(Bool, s.topics["estop_topic"], self._on_estop, estop_qos,
                                 callback_group=self.safety_group)
        if s.people_source == "pose_array":
            # raw bytes: parsed with numpy, never one Python object per pose
            self.create_subscription(PoseArray, s.topics["people_topic"], self._on_people, 10,
                                     callback_group=self.perception_group, raw=True)
        elif s.people_source == "rgbd":
            from .rgbd import RGBDPeople

            self._rgbd = RGBDPeople(self, s.topics, self._set_people,
                                    callback_group=self.perception_group)
        self._plan_trigger = self.create_guard_condition(self._on_plan,
                                                         callback_group=self.planning_group)
        self._timer = self.create_timer(s.period, self._on_timer,
                                        callback_group=self.safety_group)
        # The watchdog between ticks, without periodic work while data flow: each source has
        # a timer that every message resets; it runs out a little before the source's timeout
        # and starts a check at WATCH_RATE, which stops the robot as soon as the data are
        # stale (within the timeout plus 1 / WATCH_RATE, not plus a command period) and ends
        # when they are fresh again or the robot is stopped.
        self._watch = self.create_timer(1.0 / WATCH_RATE, self._on_watch,
                                        callback_group=self.safety_group)
        self._watch.cancel()
        self._odom_alarm = self._alarm(s.odom_timeout)
        self._people_alarm = self._alarm(s.people_timeout) \
            if s.people_source != "none" else None
        self.get_logger().info(
            f"{s.planner} on {s.profile.name}: {s.cmd_topic} "
            f"({'TwistStamped' if s.cmd_stamped else 'Twist'}) at {s.rate:g} Hz, "
            f"|v| <= {s.limits.max_v:g} m/s, |omega| <= {s.limits.max_omega:g} rad/s, "
            f"at most {s.max_people} people within {s.people_range:g} m")

    # -- inputs (safety and perception groups) --------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, msg: Odometry) -> None:
        try:
            odom = odometry_to_state(msg)
        except ValueError as exc:
            self.get_logger().warning(f"odometry ignored: {exc}", throttle_duration_sec=2.0)
            return
        self._odom = odom
        self._odom_rx = self._received_at(odom.stamp)
        self._odom_alarm.reset()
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
            goal = goal_from_pose(msg)
        except ValueError as exc:
            self.get_logger().error(f"goal_pose ignored: {exc}")
            return
        with self._lock:
            self._goal = goal
            self._arriving = False
            self._idle_announced = False
        self.get_logger().info(f"new goal ({goal[0]:.2f}, {goal[1]:.2f})")

    def _on_estop(self, msg: Bool) -> None:
        with self._lock:
            changed = self._estop.update(msg.data)
            if changed and self._estop.latched:
                self._publish_stop("emergency stop latched")
        if changed:
            if self._estop.latched:
                self.get_logger().warning("emergency stop latched")
            else:
                self.get_logger().info("emergency stop cleared")

    def _on_people(self, data: bytes) -> None:
        """A serialized PoseArray: bounded (tracking.bound_detections), then tracked."""
        s = self.settings
        try:
            stamp, frame, positions = pose_array_from_cdr(data)
        except ValueError as exc:
            self.get_logger().warning(f"people ignored: {exc}", throttle_duration_sec=2.0)
            return
        if frame not in ("", s.frame_id):
            self.get_logger().error(f"people ignored: frame {frame!r} is not "
                                    f"{s.frame_id!r}", throttle_duration_sec=2.0)
            return
        now = self._now()
        if stamp == 0.0:
            stamp = now
        odom = self._odom
        bounded = bound_detections(positions, None if odom is None else odom.position,
                                   s.people_range, s.max_people, s.tracker.merge_distance)
        self._bounded = bounded
        if bounded.over_cap or bounded.non_finite:
            self.get_logger().warning(f"people: {bounded.summary()}",
                                      throttle_duration_sec=5.0)
        try:
            people = self._tracker.step(stamp, bounded.positions)
        except ValueError as exc:
            self.get_logger().warning(f"people tracker reset: {exc}")
            self._tracker.reset()
            people = self._tracker.step(stamp, bounded.positions)
        self._set_people(people, stamp)

    def _set_people(self, people: Sequence[Person], stamp: float, groups=None) -> None:
        self._crowd = (tuple(people), stamp, groups, self._received_at(stamp))
        if self._people_alarm is not None:
            self._people_alarm.reset()

    def _received_at(self, stamp: float) -> float:
        """When data count as received, for the watchdog: now, or the message's stamp when it
        is earlier and the clocks agree within :data:`CLOCK_AGREEMENT` s. Data thus never
        look fresher than their receipt, and a stamp a clock step behind (sim time) is not
        taken as a clock step newer."""
        now = self._now()
        if stamp > 0.0 and 0.0 <= now - stamp <= CLOCK_AGREEMENT:
            return stamp
        return now

    @property
    def _people(self) -> tuple[Person, ...]:
        return self._crowd[0]

    # -- commands (callers hold the lock) -------------------------------------------------
    def _publish(self, v: float, omega: float, final: bool = False) -> None:
        if self._closed and not final:
            return
        msg = make_twist(v, omega, self.settings.cmd_stamped, self._now(),
                         self.settings.cmd_frame_id)
        self._cmd_pub.publish(msg)
        self._last_cmd = (v, omega)
        if self._odom_rx_wall is not None:
            self.latencies.append(time.perf_counter() - self._odom_rx_wall)

    def _publish_stop(self, reason: str) -> None:
        self._publish(0.0, 0.0)
        self._reason = reason
        self._pending = None

    def _status(self, level: str, message: str, values: Mapping[str, Any]) -> None:
        if self._status_pub.get_subscription_count() == 0:
            return
        b = self._bounded
        base = {"planner": self.settings.planner, "solver": self.settings.solver,
                "profile": self.settings.profile.name, "v": self._last_cmd[0],
                "omega": self._last_cmd[1], "people": len(self._people),
                "people_received": b.received if b else 0,
                "people_dropped": b.summary() if b else "",
                "overruns": self._overruns, "estop": self._estop.latched}
        base.update(values)
        self._status_pub.publish(status_array(self._now(), f"{NODE_NAME}: planner", level,
                                              message, base))

    def _stop_stale(self, kind: str, reason: str) -> None:
        """Zero for stale data; the warning once per kind of staleness, then every 5 s."""
        now = self._now()
        if kind != self._stale_kind:
            self.get_logger().warning(f"stopping: {reason}")
            self._stale_kind, self._stale_logged = kind, now
        elif now - self._stale_logged >= 5.0:
            self.get_logger().warning(f"still stopped: {reason}")
            self._stale_logged = now
        self._publish_stop(reason)

    # -- the command tick (safety group) ---------------------------------------------------
    def _on_timer(self) -> None:
        if self.settings.trigger == "timer" or \
                self._now() - self._last_step > 1.5 * self.settings.period:
            self.control_step()

    def _alarm(self, timeout: float):
        """A timer that runs out :meth:`_alarm_after` after the last reset, and then starts the
        watchdog check."""
        return self.create_timer(self._alarm_after(timeout), self._watch.reset,
                                 callback_group=self.safety_group)

    @staticmethod
    def _alarm_after(timeout: float) -> float:
        """``timeout`` less the stamp tolerance and two checks (the alarm is reset on receipt,
        the age counts from the stamp)."""
        return max(timeout - CLOCK_AGREEMENT - 2.0 / WATCH_RATE, 1.0 / WATCH_RATE)

    def _on_watch(self) -> None:
        """The watchdog check between ticks: stop at once when odometry or people are stale.
        It ends when the robot is stopped (the tick keeps the zeros going), or when every
        source is fresh again (its alarm then starts it the next time)."""
        s = self.settings
        with self._lock:
            now = self._now()
            kind, reason = self._watchdog.check(now, self._odom_rx, self._crowd[3])
            if kind:
                if kind != self._stale_kind and not self._estop.latched and \
                        self._goal is not None:
                    self._stop_stale(kind, reason)
                self._watch.cancel()
                return
            people_rx = self._crowd[3]
            if now - self._odom_rx < self._alarm_after(s.odom_timeout) and (
                    self._people_alarm is None or people_rx is None
                    or now - people_rx < self._alarm_after(s.people_timeout)):
                self._watch.cancel()

    def _warm_up(self) -> None:
        """Load the compiled kernels (exact solver, planner rollouts; numba's disk cache, or a
        compile when there is none) before the first tick, so that no tick on the control path
        waits for them; without numba, nothing."""
        from comet_opt.planners.kernels import warm_up as warm_up_planners
        from comet_opt.solvers.exact import warm_up

        t0 = time.monotonic()
        try:
            compiled = warm_up_planners()
        except ValueError as exc:            # COMET_OPT_KERNELS mistyped: named, exit 2
            raise SettingsError(str(exc)) from None
        warm_up()
        self.get_logger().info(f"kernels {'compiled' if compiled else 'numpy'}, loaded in "
                               f"{time.monotonic() - t0:.2f} s")

    def control_step(self) -> None:
        """One command tick (module docstring): a stop, a brake or a plan request."""
        s = self.settings
        now = self._now()
        self._last_step = now
        with self._lock:
            if self._estop.latched:
                self._publish_stop("emergency stop latched")
                self._status("error", "stopped: emergency stop latched (publish false on "
                             f"{s.topics['estop_topic']} to clear)", {"state": "estop"})
                return
            if self._goal is None:
                self._pending = None
                if not self._idle_announced:
                    self._publish(0.0, 0.0)
                    self._idle_announced = True
                self._status("ok", "idle: no goal", {"state": "idle"})
                return
            kind, reason = self._watchdog.check(now, self._odom_rx, self._crowd[3])
            if kind:
                self._stop_stale(kind, reason)
                self._status("warn", f"stopped: {reason}", {"state": "stopped",
                                                            "reason": reason})
                return
            if self._stale_kind:
                self.get_logger().info(f"resuming ({self._reason} cleared)")
                self._stale_kind = ""
            self._reason = ""
            to_goal = float(np.hypot(*(self._goal - self._odom.position)))
            if to_goal <= s.goal_tolerance and not self._arriving:
                # reached (SPEC §7: within the tolerance), once: braking to rest follows even
                # if it carries the robot out of the tolerance (no re-planning at speed)
                self._arriving = True
                self.get_logger().info(f"goal reached ({to_goal:.2f} m)")
            if self._arriving:
                self._pending = None
                lim = limit_command(0.0, 0.0, self._last_cmd, s.profile, s.period,
                                    s.allow_reverse)
                self._publish(lim.v, lim.omega)
                if lim.v == 0.0 and lim.omega == 0.0:
                    self.get_logger().info(f"at rest {to_goal:.2f} m from the goal")
                    self._goal = None
                    self._arriving = False
                    self._idle_announced = True
                self._status("ok", "goal reached", {"state": "arrived", "to_goal": to_goal})
                return
            if self._pending is not None:
                if time.monotonic() - self._pending_wall <= s.period:
                    # asked for less than a period of computing time ago (a simulation clock
                    # may run faster than the wall clock): still in time, keep waiting
                    return
                # the plan asked for a period ago is not there: brake within limits
                self._overruns += 1
                lim = limit_command(0.0, 0.0, self._last_cmd, s.profile, s.period,
                                    s.allow_reverse)
                self._publish(lim.v, lim.omega)
                self.get_logger().warning(
                    f"planning overran the {1e3 * s.period:.0f} ms period: braking "
                    f"({self._overruns} overruns)", throttle_duration_sec=2.0)
                self._status("warn", "braking: planning overran the period",
                             {"state": "braking", "to_goal": to_goal})
            self._ticks += 1
            self._pending = self._ticks
            self._pending_wall = time.monotonic()
        self._plan_trigger.trigger()

    # -- planning (planning group) ---------------------------------------------------------
    def _people_now(self, now: float) -> tuple[Person, ...]:
        """People moved to ``now`` with their walking vectors (constant velocity)."""
        people, stamp = self._crowd[0], self._crowd[1]
        dt = min(max(now - stamp, 0.0), self.settings.people_timeout)
        return tuple(Person(p.id, p.position + p.velocity * dt, p.velocity, p.face, p.radius)
                     for p in people)

    def _on_plan(self) -> None:
        """Plan for the tick that asked; publish only if no newer tick came meanwhile."""
        from comet_opt.planners import Observation

        s = self.settings
        with self._lock:
            request, goal, odom = self._pending, self._goal, self._odom
            v0, w0 = self._last_cmd
        if request is None or goal is None or odom is None:
            return
        now = self._now()
        obs = Observation(now, odom.position, odom.heading, v0, w0, goal,
                          self._people_now(now), self._crowd[2], dt=s.period)
        t0 = time.perf_counter()
        try:
            cmd = self.planner.step(obs)
            v, omega, mode = float(cmd.v), float(cmd.omega), str(cmd.mode)
        except Exception as exc:  # noqa: BLE001 - any planner failure must stop the robot
            why = f"planner raised {type(exc).__name__}: {exc}"
            self.get_logger().error(f"stopping: {why}\n{traceback.format_exc(limit=3)}",
                                    throttle_duration_sec=1.0)
            with self._lock:
                if self._pending == request:
                    self._publish_stop(why)
                    self._status("error", f"stopped: {why}", {"state": "stopped",
                                                              "reason": why})
            return
        solve_time = time.perf_counter() - t0
        with self._lock:
            if self._pending != request or self._estop.latched or self._goal is None:
                return                  # too late (a brake went out), or stopped meanwhile
            cap = approach_speed(float(np.hypot(*(goal - odom.position))), s.profile,
                                 s.goal_tolerance)
            capped = abs(v) > cap
            v = min(max(v, -cap), cap)
            lim = limit_command(v, omega, self._last_cmd, s.profile, s.period,
                                s.allow_reverse)
            self._publish(lim.v, lim.omega)
            self._pending = None
        if self._marker_pub.get_subscription_count() > 0:
            self._markers(obs.robot, lim.v, lim.omega, now)
        level = "ok" if getattr(cmd, "admissible", True) else "warn"
        self._status(level, f"driving: {mode}", {
            "state": "driving", "mode": mode, "phi": float(getattr(cmd, "phi", 0.0)),
            "solve_time_ms": 1e3 * solve_time,
            "clipped": ",".join(filter(None, ("approach" if capped else "", lim.clipped))),
            "to_goal": float(np.hypot(*(goal - odom.position))),
            "latency_ms": 1e3 * (time.perf_counter() - self._odom_rx_wall)})

    def _markers(self, robot: RobotState, v: float, omega: float, now: float) -> None:
        """Markers of the scene plan the planner acted on this step (never recomputed, so
        markers and command agree; None for planners without a deviation layer)."""
        scene = getattr(self.planner, "scene", None)
        path = command_arc(robot.position[0], robot.position[1], robot.heading, v, omega)
        self._marker_pub.publish(scene_markers(scene, path, self.settings.frame_id, now,
                                               method=getattr(self.planner, "method", "comet")))

    def stop_robot(self, reason: str = "shutdown", timeout: float = STOP_CONFIRM) -> None:
        """Publish a zero command (the last one: no command follows it but its repeats) and
        confirm it, for at most ``timeout`` s.

        The zero is published again every :data:`STOP_REPEAT` s until every subscriber has
        acknowledged it or ``timeout`` has passed. Waiting for the acknowledgement alone does
        not confirm anything quickly: Fast DDS (the default RMW) acknowledges a reliable sample
        only on its writer's periodic heartbeat, 0.7-2.7 s later on this machine, so a 0.5 s
        wait always ran out; each repeat is instead a fresh delivery of the zero (a reader whose
        queue was full misses one sample, not all), and an RMW that acknowledges at once (Cyclone
        DDS) ends the wait after the first.
        """
        with self._lock:
            self._publish(0.0, 0.0, final=True)
            self._reason = reason
            self._pending = None
            self._closed = True
        self._status("warn", f"stopped: {reason}", {"state": "stopped", "reason": reason})
        end = time.monotonic() + max(timeout, 0.0)
        while True:
            left = end - time.monotonic()
            try:
                if left <= 0.0 or self._cmd_pub.wait_for_all_acked(
                        Duration(seconds=min(STOP_REPEAT, left))):
                    return
            except Exception:  # noqa: BLE001 - best effort during shutdown
                return
            if end - time.monotonic() > 0.0:
                with self._lock:
                    self._publish(0.0, 0.0, final=True)


def run(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (see :func:`main`); returns the exit status.

    SIGINT and SIGTERM end the spin loop at once (the main thread runs only the short safety
    callbacks and waits at most 50 ms at a time, planning and perception run on worker
    threads, so it sees the signal within a callback and 50 ms); the node then publishes a
    zero command and confirms it (:meth:`CometPlannerNode.stop_robot`, at most
    :data:`STOP_CONFIRM` s) before the context shuts down (rclpy's own handlers would shut the
    context first).
    Queued callbacks are dropped and a running one is not waited for: none of them can publish
    a command any more (the node is closed).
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
    # the safety and default groups (e-stop, watchdog, tick; /clock) in this thread, perception
    # and planning each on a worker thread (comet_opt_ros.executor)
    executor = GroupExecutor({"perception": node.perception_group,
                              "planning": node.planning_group})
    executor.add_node(node)
    try:
        while rclpy.ok() and not stopping:
            executor.spin_once(timeout_sec=0.05)
    finally:
        node.stop_robot("shutdown")
        executor.shutdown(timeout_sec=0.0)
        executor.drop_queued()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(args: list[str] | None = None) -> int:
    """``ros2 run comet_opt_ros comet_planner [--ros-args ...]``; clean shutdown sends zero.

    Ends the process with :func:`os._exit` once :func:`run` has stopped the robot and shut the
    context down (standard streams flushed, rclpy's logging finished by the shutdown): the
    interpreter's own finalisation (~1,100 modules: numpy, scipy, casadi, shapely, rclpy) took
    0.4-0.8 s after SIGINT at load 6-7 on 2 cores, and it waits for every executor thread,
    a planning callback included. Call :func:`run` to stay in the process.
    """
    try:
        code = run(args)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - reported, then the same fast exit
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
