"""``pursuit-comet``: a small planner that steers straight at CoMet's target (no DWA).

The library's planners (``comet_opt.planners``: ``dwa-comet``, ``mpc-comet``) are the ones to
use; this one is the bridge's own minimal adapter, kept because it is easy to reason about on
a robot (one solve of the deviation problem and a proportional heading controller) and as a
reference for the ROS tests.

Each step, with ``v_rob = max_v (cos, sin)(heading)`` (the robot's intended velocity, as in
``comet_opt.planners.deviation``) and CoMet's deviation problem of that module (group PFZs,
eq. 14, and the rear zone that bounds ``|phi|`` by ``max_deviation``):

- ``free``: head for the goal;
- ``avoid`` / ``fallback`` (eqs. 15-18): head for ``heading + phi``;
- ``infeasible``: stop (SPEC §6: "the planner must stop or slow down").

Heading control: ``omega = clip(k_heading * e)`` with ``e`` the wrapped heading error, and
``v = max_v * max(0, cos e)^2``, capped by ``dist_to_goal / goal_slowdown`` so the robot
arrives slowly. The node's limiter then enforces the acceleration limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comet_opt.params import CometParams
from comet_opt.planners import Command, Observation, RobotLimits
from comet_opt.planners.deviation import comet_scene_problem, intended_robot, scene_groups
from comet_opt.solvers import solve_deviation
from comet_opt.solvers.problem import wrap_angle

__all__ = ["PursuitComet"]


@dataclass
class PursuitComet:
    """Pure pursuit of CoMet's target (module docstring); ``step(observation) -> Command``.

    Parameters
    ----------
    limits : RobotLimits
    params : CometParams
    solver : str
        Deviation solver name.
    max_deviation : float or None
        Largest ``|phi|`` (rad), None: unrestricted.
    k_heading : float
        Heading gain (1/s).
    goal_slowdown : float
        Time (s) over which the speed ramps down near the goal: ``v <= dist / goal_slowdown``.
    """

    limits: RobotLimits
    params: CometParams
    solver: str = "exact"
    max_deviation: float | None = math.pi / 2
    k_heading: float = 2.0
    goal_slowdown: float = 1.5

    def step(self, observation: Observation) -> Command:
        obs = observation
        robot = intended_robot(obs, self.limits.max_v)
        groups = scene_groups(obs, self.params, "perceived")
        problem = comet_scene_problem(robot, groups, self.params, self.max_deviation)[0]
        res = solve_deviation(problem, self.solver)
        h = robot.heading
        to_goal = robot.goal - robot.position
        dist = float(np.hypot(*to_goal))
        if res.mode == "infeasible" or res.phi is None:
            return Command(0.0, 0.0, admissible=False, mode="infeasible")
        if res.mode == "free":
            direction, phi = math.atan2(to_goal[1], to_goal[0]), 0.0
        else:
            direction, phi = h + res.phi, float(res.phi)
        e = wrap_angle(direction - h)
        w = float(np.clip(self.k_heading * e, -self.limits.max_omega, self.limits.max_omega))
        v = self.limits.max_v * max(0.0, math.cos(e)) ** 2
        v = min(v, dist / self.goal_slowdown)
        return Command(v, w, admissible=True, mode=res.mode, phi=phi)
