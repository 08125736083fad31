"""Safety layer of the bridge, free of ROS: command limits, watchdog, emergency-stop latch.

Every command the node publishes goes through :func:`limit_command`; the node publishes zero
instead of a planned command whenever :class:`Watchdog` reports stale data, the planner raised,
or :class:`EmergencyStopLatch` is latched. A stop command is exactly zero: braking to rest is the
one change that is never limited (the base's own controller brakes within its hardware limits),
so a stop is never delayed by the acceleration limits (``docs/ros.md``, "Safety").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from comet_opt.models.profiles import RobotProfile

__all__ = ["LimitedCommand", "limit_command", "approach_speed", "Watchdog",
           "EmergencyStopLatch"]


@dataclass(frozen=True)
class LimitedCommand:
    """A command after :func:`limit_command`; ``clipped`` names what was limited ('' if none)."""

    v: float
    omega: float
    clipped: str = ""


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def limit_command(v: float, omega: float, previous: tuple[float, float],
                  limits: RobotProfile, dt: float, allow_reverse: bool = False
                  ) -> LimitedCommand:
    """Clip ``(v, omega)`` to the speed limits and to the acceleration limits from ``previous``.

    ``limits`` is the robot's profile (the one robot model): ``|v| <= max_v`` (and
    ``v >= -max_reverse`` when ``allow_reverse``, else ``v >= 0``: the TurtleBot cameras look
    forward), ``|omega| <= max_omega``, and per command ``|v - v_prev| <= max_accel dt``,
    ``|omega - omega_prev| <= max_alpha dt``.

    ``dt`` is the nominal command period (s): the acceleration bound is
    ``|v - v_prev| <= max_accel * dt`` per command, so it holds for consecutive commands
    whatever the timer jitter (a late command only makes the real acceleration smaller).
    Non-finite input becomes a stop toward zero within the same limits and is reported as
    ``clipped="nan"``. ``previous`` is assumed to be within the speed limits.
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be a finite number > 0, got {dt!r}")
    v_prev, w_prev = float(previous[0]), float(previous[1])
    what = []
    if not (math.isfinite(v) and math.isfinite(omega)):
        v, omega = 0.0, 0.0
        what.append("nan")
    v_lo = -limits.max_reverse if allow_reverse else 0.0
    v_c = _clip(float(v), v_lo, limits.max_v)
    w_c = _clip(float(omega), -limits.max_omega, limits.max_omega)
    if v_c != v or w_c != omega:
        what.append("speed")
    dv, dw = limits.max_accel * dt, limits.max_alpha * dt
    v_a = _clip(v_c, v_prev - dv, v_prev + dv)
    w_a = _clip(w_c, w_prev - dw, w_prev + dw)
    if v_a != v_c or w_a != w_c:
        what.append("acceleration")
    # previous within the speed box and the box is convex: the result stays in the box.
    v_a = _clip(v_a, v_lo, limits.max_v)
    w_a = _clip(w_a, -limits.max_omega, limits.max_omega)
    return LimitedCommand(v_a, w_a, ",".join(what))


def approach_speed(to_goal: float, limits: RobotProfile, tolerance: float) -> float:
    """Largest speed (m/s) from which the robot brakes to rest within ``to_goal - tolerance /
    2``: ``sqrt(2 max_accel (to_goal - tolerance / 2))``, at most ``max_v`` (0 within half the
    tolerance); so it comes to rest within about half the ``tolerance`` after entering it.

    The node caps every planned ``|v|`` by it: the planners score a rollout that passes within
    the tolerance as arrived whatever its speed there, and a robot whose braking distance from
    top speed exceeds the tolerance (the TurtleBot 2: 0.82 m from 0.7 m/s at 0.3 m/s^2, with a
    0.3 m tolerance) came at its goal at speed, overshot it and circled it (``docs/ros.md``).
    It binds only on such robots (the TurtleBot 3 and 4 brake from top speed within 0.11 m,
    less than half the 0.3 m tolerance).
    """
    d = float(to_goal) - 0.5 * float(tolerance)
    d = max(d, 0.0) if math.isfinite(d) else 0.0
    return min(float(limits.max_v), math.sqrt(2.0 * float(limits.max_accel) * d))


@dataclass
class Watchdog:
    """Staleness of the inputs: returns why the robot must stop, or '' when data are fresh.

    Parameters
    ----------
    odom_timeout : float
        Largest age (s) of the last odometry message, > 0.
    people_timeout : float or None
        Largest age (s) of the last people message; ``None`` when no people source is used.

    Ages are measured on the node's clock between the *receipt* of a message and now, so a
    sender's wrong clock cannot make old data look fresh.
    """

    odom_timeout: float
    people_timeout: float | None = None

    def check(self, now: float, odom_received: float | None,
              people_received: float | None) -> tuple[str, str]:
        """``(kind, sentence)``: kind '' (fresh), ``odometry`` or ``people``; the sentence says
        which data are missing or how old they are (it changes with the age, the kind does
        not: log on a change of kind)."""
        if odom_received is None:
            return "odometry", "no odometry received yet"
        age = now - odom_received
        if age > self.odom_timeout:
            return "odometry", f"odometry is {age:.2f} s old (timeout {self.odom_timeout:.2f} s)"
        if self.people_timeout is not None:
            if people_received is None:
                return "people", "no people data received yet"
            age = now - people_received
            if age > self.people_timeout:
                return "people", (f"people data are {age:.2f} s old "
                                  f"(timeout {self.people_timeout:.2f} s)")
        return "", ""

    def reason(self, now: float, odom_received: float | None,
               people_received: float | None) -> str:
        """'' when fresh, else a sentence saying which data are missing or how old they are."""
        return self.check(now, odom_received, people_received)[1]


@dataclass
class EmergencyStopLatch:
    """``std_msgs/Bool`` emergency stop: ``True`` latches, only an explicit ``False`` clears.

    Losing the e-stop publisher does not clear the latch; a ``True`` received while latched
    keeps it latched.
    """

    latched: bool = False

    def update(self, engaged: bool) -> bool:
        """Apply one message; returns whether the latch changed."""
        new = bool(engaged)
        changed = new != self.latched
        self.latched = new
        return changed
