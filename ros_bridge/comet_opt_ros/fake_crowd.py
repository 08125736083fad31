"""A fake crowd: people moving at constant velocity, published as ``geometry_msgs/PoseArray``.

People do not react to the robot (the paper's simulated crowds are non-cooperative). Each
message carries positions only, in ``frame_id`` (the odometry frame), in the order of the
scenario; identities and velocities are for the receiver to estimate
(:mod:`comet_opt_ros.tracking`). ``shuffle: true`` permutes the order in every message, to show
that the receiver does not rely on it.

Parameters: ``scenario`` (a name of :data:`SCENARIOS`, or ``""`` to use ``positions`` and
``velocities``: flat lists ``[x1, y1, x2, y2, ...]``), ``rate`` (Hz), ``topic``, ``frame_id``,
``shuffle``, ``seed``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from .conversions import pose_array_from_positions
from .spin import spin_node

__all__ = ["CrowdScenario", "SCENARIOS", "FakeCrowd", "main"]


@dataclass(frozen=True)
class CrowdScenario:
    """A robot start and goal and people with constant velocities (world frame, SI).

    ``groups`` names the intended groups (indices into ``positions``) and their expected
    cohesion level under the default ``CometParams``, for tests and demos to check against.
    """

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float]
    positions: np.ndarray
    velocities: np.ndarray
    groups: Mapping[str, tuple[int, ...]]
    description: str = ""

    def people_at(self, t: float) -> np.ndarray:
        """Positions ``p_0 + v t`` at scenario time ``t`` (s), ``(n, 2)``."""
        return self.positions + self.velocities * t


def _scenario(name, start, goal, people, groups, description) -> CrowdScenario:
    arr = np.array(people, dtype=float).reshape(-1, 4)
    P, V = arr[:, :2].copy(), arr[:, 2:].copy()
    P.setflags(write=False)
    V.setflags(write=False)
    return CrowdScenario(name, start, goal, P, V, MappingProxyType(groups), description)


#: Built-in scenes. ``high_cohesion``: a standing group of three, 0.5 m apart, on the straight
#: line to the goal (C_tot ~ 5.5, high): CoMet steers around it. ``low_cohesion``: a loose
#: pair, 1.3 m apart, walking slowly head-on (C_tot ~ 2, low), flanked by two standing
#: high-cohesion groups that close the way ahead: CoMet's fallback (eqs. 17-18) takes the robot
#: between the pair's members.
SCENARIOS: Mapping[str, CrowdScenario] = MappingProxyType({s.name: s for s in (
    _scenario("high_cohesion", (0.0, 0.0, 0.0), (7.0, 0.0),
              [(4.0, -0.35, 0, 0), (4.0, 0.45, 0, 0), (4.4, 0.05, 0, 0)],
              {"high": (0, 1, 2)},
              "a standing high-cohesion group of three on the way to the goal"),
    _scenario("low_cohesion", (0.0, 0.0, 0.0), (6.0, 0.0),
              [(3.6, -0.72, -0.15, 0), (3.6, 0.72, -0.15, 0),
               (3.4, 1.8, 0, 0), (3.4, 2.3, 0, 0), (3.8, 2.05, 0, 0),
               (3.4, -1.8, 0, 0), (3.4, -2.3, 0, 0), (3.8, -2.05, 0, 0)],
              {"low": (0, 1), "high_left": (2, 3, 4), "high_right": (5, 6, 7)},
              "a loose pair walking head-on between two standing high-cohesion groups"),
    _scenario("empty", (0.0, 0.0, 0.0), (3.0, 0.0), [], {}, "nobody"),
)})


class FakeCrowd(Node):
    """The fake crowd node (module docstring); ``published`` records ``(t, positions)``."""

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None,
                 cli_args: list[str] | None = None, node_name: str = "fake_crowd") -> None:
        super().__init__(node_name, context=context, cli_args=cli_args,
                         parameter_overrides=parameter_overrides or [])
        name = self.declare_parameter("scenario", "high_cohesion").value
        pos = self.declare_parameter("positions", [0.0]).value
        vel = self.declare_parameter("velocities", [0.0]).value
        rate = self.declare_parameter("rate", 10.0).value
        topic = self.declare_parameter("topic", "people").value
        self.frame_id = self.declare_parameter("frame_id", "odom").value
        self.shuffle = self.declare_parameter("shuffle", False).value
        self._rng = np.random.default_rng(self.declare_parameter("seed", 0).value)
        if name:
            if name not in SCENARIOS:
                raise ValueError(f"scenario: unknown {name!r}; known: {', '.join(SCENARIOS)}")
            self.scenario = SCENARIOS[name]
        else:
            P = np.asarray(pos, float).reshape(-1, 2)
            V = np.asarray(vel, float).reshape(-1, 2)
            if P.shape != V.shape:
                raise ValueError("velocities: must have as many entries as positions")
            people = np.hstack([P, V]).tolist()
            self.scenario = _scenario("custom", (0.0, 0.0, 0.0), (0.0, 0.0), people, {},
                                      "from parameters")
        if not rate > 0:
            raise ValueError(f"rate: must be > 0, got {rate!r}")
        self.published: list[tuple[float, np.ndarray]] = []
        self.t0: float | None = None
        self._pub = self.create_publisher(PoseArray, topic, 10)
        self.create_timer(1.0 / rate, self._tick)

    def _tick(self) -> None:
        t = self.get_clock().now().nanoseconds * 1e-9
        if self.t0 is None:
            self.t0 = t
        P = self.scenario.people_at(t - self.t0)
        V = self.scenario.velocities
        order = self._rng.permutation(len(P)) if self.shuffle else np.arange(len(P))
        self.published.append((t, P))
        self._pub.publish(pose_array_from_positions(t, P[order], V[order], self.frame_id))


def main(args: list[str] | None = None) -> int:
    """``ros2 run comet_opt_ros fake_crowd [--ros-args -p scenario:=low_cohesion]``."""
    return spin_node(FakeCrowd, args)


if __name__ == "__main__":
    sys.exit(main())
