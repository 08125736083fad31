"""``mpc-comet``: the unicycle MPC of :mod:`comet_opt.solvers.mpc` fed with CoMet's deviation.

Each step the deviation layer builds the scene plan exactly as for DWA + CoMet
(:class:`~comet_opt.planners.steering.DeviationLayer`: the intended robot, the walls, the same
``max_deviation``, the ``solver`` option) and the
:class:`~comet_opt.solvers.mpc.MPCController` gets CoMet's result, the scene's zones that are
not cone limits (the group and individual PFZs, moving with their groups' mean velocities,
eq. 13, and the static wall zones, which keep the robot's centre a robot radius from every
wall) and, because a PFZ is where a group will be after ``t_h``, every person within ``near``
metres as a body to keep clear of (the MPC's per-person constraint: robot radius + person
radius + margin from each predicted position, at every stage and in every mode). In
``fallback`` mode the MPC may enter the chosen group's zone (its own rule); the people inside
it stay obstacles. ``admissible`` (informational) is the braking test DWA uses
(:func:`comet_opt.planners.dwa.window_admissible`); a braking fallback of the controller is
reported as mode ``brake``. The controller's time budget is 1 s so that results do not depend
on the machine's speed (determinism of the sweep).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from comet_opt.core.errors import InputError
from comet_opt.core.planning import Command, Observation, check_observation

from .base import PlannerContext
from .dwa import person_radii, window_admissible
from .steering import DeviationOptions, SteeredPlanner

__all__ = ["MPCCometOptions", "MPCComet"]


@dataclass(frozen=True)
class MPCCometOptions(DeviationOptions):
    """The deviation layer's options and the MPC's.

    Attributes
    ----------
    horizon : int
        MPC stages (of the control period each): 15 x 0.2 s = 3 s, which covers braking from
        the TurtleBot 2's top speed (2.3 s at 0.3 m/s^2) plus a reaction period.
    backend : str
        MPC backend (:func:`comet_opt.solvers.mpc.available_backends`).
    near : float
        People within this distance (m) are given to the MPC as bodies to keep clear of.
    reverse : bool
        Let the MPC back away, down to the profile's ``max_reverse``.
    """

    horizon: int = 15
    backend: str = "rti-daqp"
    near: float = 3.0
    reverse: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.horizon < 2:
            raise InputError(f"horizon: must be an integer >= 2, got {self.horizon!r}")
        if not self.near > 0:
            raise InputError(f"near: must be > 0, got {self.near!r}")


class MPCComet(SteeredPlanner):
    """CoMet deviation + unicycle MPC (module docstring)."""

    Options = MPCCometOptions
    name = "mpc-comet"
    method = "comet"

    def __init__(self, context: PlannerContext, options: MPCCometOptions | None = None
                 ) -> None:
        from comet_opt.solvers.mpc import MPCController, MPCSettings

        super().__init__(context, options)
        o = self.options
        self.last_result = None
        self.controller = MPCController(context.robot, MPCSettings(
            N=o.horizon, dt=context.dt, backend=o.backend, time_budget=1.0,
            v_min=None if o.reverse else 0.0))

    def make_base(self):
        return None

    def step(self, observation: Observation) -> Command:
        from comet_opt.solvers.mpc import MPCObservation

        obs = check_observation(observation)
        self.scene = scene = self.layer.scene(obs)
        res = scene.comet
        zones = [z for z in scene.zones if z.kind != "cone"]
        if res.zone is not None:                        # the fallback zone, by identity
            res = replace(res, zone=next(k for k, z in enumerate(zones)
                                         if z is scene.zones[res.zone]))
        vel = np.array([np.zeros(2) if z.velocity is None else z.velocity for z in zones],
                       float).reshape(-1, 2)
        near = [p for p in obs.people          # bodies now (PFZs are where groups will be)
                if float(np.hypot(*(p.position - obs.robot.position))) <= self.options.near]
        r = obs.robot
        state = [r.position[0], r.position[1], r.heading, obs.v, obs.omega]
        cmd = self.controller.step(MPCObservation(
            state, r.goal, res, zones, vel if zones else None, people=near,
            people_radii=person_radii(near, self.context.person_radius) if near else None))
        self.last_result = cmd                   # the plan behind the command (MPCResult)
        admissible = window_admissible(obs, self.robot, person_radius=self.context.person_radius)
        mode = "frozen" if not admissible else ("brake" if cmd.fallback else res.mode)
        phi = 0.0 if res.phi is None or res.mode == "free" else float(res.phi)
        return Command(float(cmd.v), float(cmd.omega), admissible, mode, phi)


