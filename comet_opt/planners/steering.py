"""The deviation layer: CoMet's or Frozone's deviation turned into steering for a base planner.

Each step the layer asks the scene pipeline (:func:`comet_opt.method.scene.plan_scene`) for the
deviation ``phi`` (SPEC §6) with the robot's velocity taken as ``v_pref (cos, sin)(heading)``
(``v_pref`` = the profile's top speed, so the circle ``p(phi)`` is where the robot *intends* to
be after ``t_h``, not where a braking robot would be **[choice]**), with the scene's walls and
the deviation limit, and hands the base planner (DWA, the TTC sampler, ...) a :class:`Steer`:

* ``free``: no steering (the base planner heads for the goal);
* ``avoid`` / ``phi_1`` / ``phi_2``: head for the world direction ``heading + phi``;
* ``fallback`` (CoMet, eqs. 17-18): the social margin to the members of the chosen
  low-cohesion group is dropped (the robot passes through that group, avoiding contact only;
  the paper assumes people cooperate in dense crowds) and the base planner heads for the goal
  **[choice]**: ``p(phi)`` must lie inside the group's zone, and with a long circle
  (``|v| t_h`` of 2 m) that point often lies along a thin zone rather than through it, so
  steering at it made the robot slide along a wall of people instead of crossing it. The layer
  stays committed to that group (margin dropped) for ``t_h`` after the last fallback step, so
  that the robot does not stop half-way through when the circle leaves the group's zone;
* ``infeasible``: no deviation exists, so the robot slows down (SPEC §6: "stop or slow down"):
  the goal with the speed capped at ``infeasible_speed`` of the top speed (half under DWA,
  0.75 under the time-to-collision sampler).

The base planner still checks every candidate against every person and wall, so a deviation
never overrides collision avoidance. ``max_deviation`` **[choice]** limits ``|phi|`` (default
60 deg): without it a robot outside every zone always finds an unblocked point behind it, so
the fallback could never trigger in front of a wall of people (``docs/evaluation.md``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from comet_opt.core.errors import InputError
from comet_opt.core.planning import Command, Observation, check_observation
from comet_opt.core.types import RobotState
from comet_opt.method.scene import ScenePlan, plan_scene
from comet_opt.models.profiles import RobotProfile

from .base import GROUPINGS, BasePlanner, PlannerContext, PlannerOptions

__all__ = ["DeviationOptions", "Steer", "DeviationLayer", "SteeredPlanner", "intended_robot",
           "METHODS"]

METHODS = ("comet", "frozone")
_log = logging.getLogger(__name__)


def intended_robot(obs: Observation, speed: float) -> RobotState:
    """The robot with ``v_rob = speed (cos, sin)(heading)`` (module docstring)."""
    h = obs.robot.heading
    return RobotState(obs.robot.position, h, [speed * math.cos(h), speed * math.sin(h)],
                      obs.robot.goal)


@dataclass(frozen=True)
class DeviationOptions(PlannerOptions):
    """Options every deviation layer shares (CoMet and Frozone on any base planner).

    Attributes
    ----------
    grouping : {"auto", "oracle", "perceived"}
        Where groups come from (:data:`comet_opt.planners.base.GROUPINGS`); ``auto`` uses the
        observation's known groups when it carries any and classifies them otherwise (said
        once in the log). Frozone decides on individuals either way.
    max_deviation : float or None
        Largest ``|phi|`` (rad), default 60 deg; None: unrestricted (SPEC §6).
    solver : str
        Deviation solver (:func:`comet_opt.solvers.available_solvers`).
    infeasible_speed : float
        In ``infeasible`` mode (SPEC §6: stop or slow down) the speed is capped at this
        fraction of the top speed (in (0, 1]; 1: no cap).
    """

    grouping: str = "auto"
    max_deviation: float | None = math.pi / 3
    solver: str = "exact"
    infeasible_speed: float = 0.5

    def __post_init__(self) -> None:
        if self.grouping not in GROUPINGS:
            raise InputError(f"grouping: must be one of {GROUPINGS}, got {self.grouping!r}")
        m = self.max_deviation
        if m is not None and (math.isinf(m)):
            object.__setattr__(self, "max_deviation", None)
        elif m is not None and not (math.isfinite(m) and 0 < m <= math.pi):
            raise InputError(f"max_deviation: must be in (0, pi] rad or None, got {m!r}")
        f = self.infeasible_speed
        if isinstance(f, bool) or not (isinstance(f, (int, float)) and 0 < f <= 1):
            raise InputError(f"infeasible_speed: must be a number in (0, 1], got {f!r}")
        if not isinstance(self.solver, str) or not self.solver:
            raise InputError(f"solver: must be a solver name, got {self.solver!r}")


@dataclass(frozen=True)
class Steer:
    """What a deviation layer asks of the base planner for one step (module docstring)."""

    mode: str
    phi: float | None
    direction: float | None = None
    relaxed_ids: frozenset[int] = frozenset()
    speed_cap: float | None = None


class DeviationLayer:
    """CoMet's or Frozone's deviation as steering (module docstring).

    Parameters
    ----------
    method : {"comet", "frozone"}
    robot : RobotProfile
    params : CometParams
    options : DeviationOptions
    """

    def __init__(self, method: str, robot: RobotProfile, params, options: DeviationOptions
                 ) -> None:
        if method not in METHODS:
            raise InputError(f"method: must be one of {METHODS}, got {method!r}")
        self.method = method
        self.robot = robot
        self.params = params
        self.options = options
        self._committed: frozenset[int] = frozenset()
        self._commit_until = -math.inf
        self._said_grouping = False

    def known_groups(self, obs: Observation):
        """The groups to plan with (None: classify), per :attr:`DeviationOptions.grouping`."""
        g = self.options.grouping
        if g == "perceived":
            return None
        if obs.groups is None:
            if not self._said_grouping:
                _log.warning("%s: the observations carry no groups; classifying them from the "
                             "people (grouping 'perceived', SPEC §2)", self.method)
                self._said_grouping = True
            return None
        return obs.groups

    def scene(self, obs: Observation) -> ScenePlan:
        """The scene plan for this observation (the intended robot, walls, the limit)."""
        return plan_scene(intended_robot(obs, self.robot.max_v), obs.people, self.params,
                          known_groups=self.known_groups(obs), walls=obs.walls,
                          wall_inflation=self.robot.radius,
                          max_deviation=self.options.max_deviation, solver=self.options.solver)

    def steer(self, obs: Observation) -> tuple[Steer, ScenePlan]:
        """The steering for this observation and the scene plan it comes from."""
        scene = self.scene(obs)
        if self.method == "frozone":
            mode, phi, relaxed = scene.frozone.mode, scene.frozone.phi, frozenset()
        else:
            mode, phi, relaxed = scene.comet.mode, scene.comet.phi, scene.relaxed_ids
        t = obs.time
        if relaxed:                        # commit to the fallback group for t_h seconds
            self._committed, self._commit_until = relaxed, t + self.params.t_h
        elif t <= self._commit_until:
            relaxed = self._committed
        if mode == "infeasible" or phi is None:
            cap = self.options.infeasible_speed
            return Steer("infeasible", phi, None, relaxed,
                         None if cap >= 1.0 else cap * self.robot.max_v), scene
        direction = None if mode in ("free", "fallback") else obs.robot.heading + phi
        return Steer(mode, phi, direction, relaxed), scene


class SteeredPlanner(BasePlanner):
    """A base planner steered by a :class:`DeviationLayer` (DWA + CoMet, DWA + Frozone, ...).

    Subclasses set :attr:`method` and build their base planner in :meth:`make_base`; the base
    planner needs ``control(observation, direction, relaxed_ids, speed_cap) -> Command``.
    """

    method = "comet"

    def __init__(self, context: PlannerContext, options: DeviationOptions | None = None
                 ) -> None:
        super().__init__(context, options)
        self.layer = DeviationLayer(self.method, context.robot, context.params, self.options)
        self.base = self.make_base()

    def make_base(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, observation: Observation) -> Command:
        steer, self.scene = self.layer.steer(check_observation(observation))
        cmd = self.base.control(observation, steer.direction, steer.relaxed_ids,
                                steer.speed_cap)
        phi = 0.0 if steer.phi is None or steer.mode == "free" else float(steer.phi)
        return Command(cmd.v, cmd.omega, cmd.admissible,
                       steer.mode if cmd.admissible else "frozen", phi)
