"""MPC + CoMet: the unicycle MPC of :mod:`comet_opt.solvers.mpc` fed with CoMet's deviation.

Each step the adapter computes CoMet's deviation exactly as DWA + CoMet does
(:func:`~comet_opt.planners.deviation.comet_scene_problem`, with the same ``max_deviation``
choice), and hands the :class:`~comet_opt.solvers.mpc.MPCController` the deviation result,
the group PFZs (moving with their groups' mean velocities, eq. 13) and, because a PFZ is where
a group will be after ``t_h``, every person within ``near`` metres as a body to keep clear of
(the MPC's per-person constraint: robot radius + person radius + margin from each predicted
position, at every stage and in every mode). In ``fallback`` mode the MPC may enter the chosen
group's zone (its own rule); the people inside it stay obstacles. ``admissible`` is the
freeze test every planner of the simulation shares
(:func:`comet_opt.planners.dwa.window_admissible`: some command of the dynamic window still
lets the robot brake to rest before touching a body or a wall); a braking fallback of the
controller is reported as mode ``brake`` and counts as a freeze only through SPEC §7's second
criterion (stopped for 1 s or more). The controller's time budget is set to 1 s so that
results do not depend on the machine's speed (determinism of the sweep).
"""

from __future__ import annotations

import math

import numpy as np

from comet_opt.models.profiles import RobotProfile
from comet_opt.params import CometParams

from .base import Command, Observation, PlannerContext, RobotLimits
from .deviation import comet_scene_problem, intended_robot, scene_groups
from .dwa import window_admissible

__all__ = ["MPCCometPlanner"]


class MPCCometPlanner:
    """CoMet deviation + unicycle MPC (module docstring).

    Parameters
    ----------
    limits : RobotLimits
    params : CometParams
    dt : float
        Control period (s); also the MPC stage step.
    horizon : int
        MPC stages.
    backend : str
        MPC backend (:func:`comet_opt.solvers.mpc.available_backends`).
    grouping : {"oracle", "perceived"}
    max_deviation : float or None
    near : float
        People within this distance (m) are given to the MPC as bodies to keep clear of.
    """

    def __init__(self, limits: RobotLimits, params: CometParams | None = None,
                 dt: float = 0.2, horizon: int = 10, backend: str = "rti-daqp",
                 grouping: str = "oracle", max_deviation: float | None = math.pi / 3,
                 near: float = 3.0) -> None:
        from comet_opt.solvers.mpc import MPCController, MPCSettings

        self.limits = limits
        self.params = CometParams() if params is None else params
        self.grouping = grouping
        self.max_deviation = max_deviation
        self.near = near
        profile = RobotProfile("simulated", limits.max_v, limits.max_omega, limits.max_accel,
                               limits.max_alpha, limits.radius,
                               source="comet_opt.planners.mpc: from the simulator's limits")
        self.controller = MPCController(profile, MPCSettings(N=horizon, dt=dt, backend=backend,
                                                             time_budget=1.0))

    @classmethod
    def from_context(cls, ctx: PlannerContext) -> MPCCometPlanner:
        o = ctx.options
        return cls(ctx.limits, ctx.params, ctx.dt, int(o.get("mpc_horizon", 10)),
                   o.get("mpc_backend", "rti-daqp"), o.get("grouping", "oracle"),
                   o.get("max_deviation", math.pi / 3))

    def step(self, observation: Observation) -> Command:
        from comet_opt.solvers.mpc import MPCObservation

        obs = observation
        robot = intended_robot(obs, self.limits.max_v)
        groups = scene_groups(obs, self.params, self.grouping)
        problem, members, velocities = comet_scene_problem(robot, groups, self.params,
                                                           self.max_deviation)
        # (walls are left out here: the MPC has no wall constraints, DWA-style planners do)
        from comet_opt.solvers import solve_deviation

        res = solve_deviation(problem, "exact")
        n = len(problem.zones) - (2 if self.max_deviation is not None and problem.zones else 0)
        zones = list(problem.zones[:n])
        vel = [np.asarray(v, float) for v in velocities[:n]]
        near = [p for p in obs.people          # bodies now (PFZs are where groups will be)
                if float(np.hypot(*(p.position - obs.robot.position))) <= self.near]
        state = [obs.robot.position[0], obs.robot.position[1], obs.robot.heading, obs.v, obs.w]
        cmd = self.controller.step(MPCObservation(
            state, obs.robot.goal, res, zones,
            np.asarray(vel, float).reshape(-1, 2) if zones else None, people=near))
        admissible = window_admissible(obs, self.limits)     # the shared freeze test
        mode = "frozen" if not admissible else ("brake" if cmd.fallback else res.mode)
        phi = 0.0 if res.phi is None or res.mode == "free" else float(res.phi)
        return Command(float(cmd.v), float(cmd.omega), admissible, mode, phi)
