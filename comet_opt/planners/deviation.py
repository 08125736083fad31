"""DWA steered by a deviation angle: DWA + Frozone and DWA + CoMet (the paper's Table III).

Each step the planner asks the deviation method for ``phi`` (SPEC §6) with the robot's
velocity taken as ``v_pref (cos, sin)(heading)`` (``v_pref`` = the profile's top speed, so the
circle ``p(phi)`` is where the robot *intends* to be after ``t_h``, not where a braking robot
would be **[choice]**), and hands DWA the world direction ``heading + phi`` to head for instead
of the goal. DWA still checks every candidate against every person and wall, so a deviation
never overrides collision avoidance. Modes:

* ``free``: plain DWA towards the goal;
* ``avoid`` / ``phi_1`` / ``phi_2``: DWA towards ``heading + phi``;
* ``fallback`` (CoMet, eqs. 17-18): the social margin to the members of the chosen
  low-cohesion group is dropped (the robot passes through that group, avoiding contact only;
  the paper assumes people cooperate in dense crowds) and DWA heads for the goal **[choice]**:
  ``p(phi)`` must lie inside the group's zone, and with a long circle (``|v| t_h`` of 2 m) that
  point often lies along a thin zone rather than through it, so steering at it made the robot
  slide along a wall of people instead of crossing it. The planner
  stays committed to that group (margin dropped) for ``t_h`` after the last fallback step, so
  that it does not stop half-way through when the circle ``p(phi)`` leaves the group's zone;
* ``infeasible``: no deviation exists, so the robot slows down (SPEC §6: "stop or slow down"):
  DWA towards the goal with the speed capped at half the top speed.

``max_deviation`` **[choice]**: deviations are limited to ``|phi| <= max_deviation`` (default
60 deg: the robot does not turn away further in one deviation). For CoMet this is exact: two
zones covering the circle beyond the rays at ``+-max_deviation`` (individuals' zones, never
fallback candidates) are added to the problem, so the exact solver's ``avoid`` looks ahead only
and its ``fallback`` triggers when the forward cone is blocked. Without the limit a robot
outside every zone always finds an unblocked point behind it, so the fallback of eqs. 17-18
could never trigger in front of a wall of people. For the same reason the corridor's walls
enter CoMet's problem as zones of their own (:func:`wall_zones`, never fallback candidates).
Frozone gets the same treatment (:func:`frozone_scene_deviation`: the same wall and cone
zones in its ``phi_1`` problem, ``phi_2`` only within the bound), so both share ``t_h``, the
constraint, the inflation, the sensing box, the walls and the limit. ``max_deviation=None``
gives the unrestricted SPEC §6 problems.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from comet_opt.cohesion import group_cohesion
from comet_opt.freezing_zone import (
    frozone_zone,
    group_is_potentially_freezing,
    group_zone,
    in_sensing_box,
    potentially_freezing_people,
    to_robot_frame,
)
from comet_opt.groups import classify_groups
from comet_opt.params import CometParams
from comet_opt.solvers import solve_deviation
from comet_opt.solvers.problem import DeviationProblem, DeviationResult, Zone, wrap_angle
from comet_opt.types import Group, Person, RobotState

from .base import Command, Observation, PlannerContext, RobotLimits
from .dwa import DWAConfig, dwa_control

__all__ = ["GROUPINGS", "DeviationDWA", "outside_cone_zones", "wall_zones", "scene_groups",
           "comet_scene_problem", "frozone_scene_deviation", "intended_robot"]

GROUPINGS = ("oracle", "perceived")


def intended_robot(obs: Observation, speed: float) -> RobotState:
    """The robot with ``v_rob = speed (cos, sin)(heading)`` (module docstring)."""
    h = obs.robot.heading
    return RobotState(obs.robot.position, h, [speed * math.cos(h), speed * math.sin(h)],
                      obs.robot.goal)


def outside_cone_zones(robot: RobotState, radius: float, max_deviation: float
                       ) -> tuple[Zone, Zone]:
    """Two zones (individuals' zones, never fallback candidates) that block every
    ``|phi| > max_deviation`` of the circle of ``radius``: the half-planes beyond the rays at
    ``+-max_deviation``, cut to a square of side ``4 radius``. The rays themselves lie on the
    zones' boundaries, so ``phi = +-max_deviation`` stay admissible (zones are closed sets)."""
    c = robot.position
    R = 2.0 * radius
    out = []
    for side in (1.0, -1.0):
        a = robot.heading + side * max_deviation
        d = np.array([math.cos(a), math.sin(a)])           # the ray
        n = side * np.array([-d[1], d[0]])                  # outward, away from the cone
        out.append(Zone(np.array([c + R * d, c - R * d, c - R * d + R * n, c + R * d + R * n]),
                        None))
    return out[0], out[1]


def wall_zones(walls: np.ndarray, inflation: float) -> list[Zone]:
    """Static walls as zones (individuals' zones, never fallback candidates) **[choice]**:
    each segment inflated into a rectangle by ``inflation`` (the robot radius), so that a
    deviation never points into a wall. Empty when there are no walls."""
    out = []
    for a, b in np.asarray(walls, float).reshape(-1, 2, 2):
        d = b - a
        L = float(np.hypot(*d))
        if L <= 0:
            continue
        d = d / L
        n = np.array([-d[1], d[0]]) * inflation
        e = d * inflation
        out.append(Zone(np.array([a - e + n, b + e + n, b + e - n, a - e - n]), None))
    return out


def scene_groups(obs: Observation, params: CometParams, grouping: str
                 ) -> list[tuple[Group, float | None]]:
    """Groups (size >= 2, with ``C_tot``) and individuals (cohesion None) among the people.

    ``oracle``: the scenario's groups with their pre-assigned cohesion (computed by eqs. 7-12
    when the scenario gives none); ``perceived``: classified from positions and velocities
    (SPEC §2) with computed cohesion (SPEC §3).
    """
    people = obs.people
    by_id = {p.id: p for p in people}
    out: list[tuple[Group, float | None]] = []
    if grouping == "oracle":
        grouped: set[int] = set()
        for kg in obs.groups:
            members = tuple(by_id[i] for i in kg.ids if i in by_id)
            if len(members) >= 2:
                g = Group(members)
                c = kg.cohesion
                if c is None:
                    c = group_cohesion(g, people, params).C_tot
                out.append((g, float(c)))
                grouped.update(g.ids)
        out += [(Group((p,)), None) for p in people if p.id not in grouped]
        return out
    found = classify_groups(people, params)
    for ids in found.groups:
        g = Group(tuple(by_id[i] for i in ids))
        out.append((g, group_cohesion(g, people, params).C_tot))
    out += [(Group((by_id[i],)), None) for i in found.individuals]
    return out


def comet_scene_problem(robot: RobotState, groups: Sequence[tuple[Group, float | None]],
                        params: CometParams, max_deviation: float | None,
                        walls: np.ndarray | None = None, wall_inflation: float = 0.2
                        ) -> tuple[DeviationProblem, list[tuple[int, ...]], list[np.ndarray]]:
    """CoMet's deviation problem (eqs. 13-18): one zone per potentially freezing group.

    Returns the problem and, per zone, the member ids of its group and its mean velocity
    ``v_avg``. The zones of the groups come first; after them (only when some group zone
    exists) the :func:`wall_zones` and the two :func:`outside_cone_zones`, with no members and
    zero velocity.
    """
    zones: list[Zone] = []
    members: list[tuple[int, ...]] = []
    velocities: list[np.ndarray] = []
    for g, cohesion in groups:
        P = to_robot_frame(g.positions, robot)
        if not in_sensing_box(P, params).any():          # cheap pre-filter of Definition V.1
            continue
        if group_is_potentially_freezing(robot, g, params):
            zones.append(group_zone(g, params, cohesion))
            members.append(g.ids)
            velocities.append(g.mean_velocity)
    if zones and walls is not None and len(walls):
        for z in wall_zones(walls, wall_inflation):
            zones.append(z)
            members.append(())
            velocities.append(np.zeros(2))
    if max_deviation is not None and zones:
        zones += outside_cone_zones(robot, float(np.hypot(*robot.velocity)) * params.t_h,
                                    max_deviation)
        members += [(), ()]
        velocities += [np.zeros(2), np.zeros(2)]
    problem = DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h,
                               tuple(zones), params.constraint, params.fallback_max_cohesion)
    return problem, members, velocities


def frozone_scene_deviation(robot: RobotState, people: Sequence[Person], params: CometParams,
                            max_deviation: float | None, walls: np.ndarray | None = None,
                            wall_inflation: float = 0.2) -> tuple[str, float | None]:
    """Frozone's ``(mode, phi_froz)`` (eqs. 1-4, SPEC §6) with the same extra zones as CoMet.

    The Frozone PFZ of the potentially freezing people is the problem's only person zone;
    when it exists the :func:`wall_zones` and the two :func:`outside_cone_zones` are added
    exactly as in :func:`comet_scene_problem`, so ``phi_1`` (the ``avoid`` solution) looks
    ahead only and never points into a wall. ``phi_2`` (towards the nearest potentially
    freezing person) is taken only when ``|phi_2| <= max_deviation``. Modes: ``free``,
    ``phi_1``, ``phi_2``, ``infeasible`` (as :func:`comet_opt.planner.frozone_deviation`).
    """
    pf = potentially_freezing_people(robot, sorted(people, key=lambda p: p.id), params)
    zone = frozone_zone(pf, params)
    if zone is None:
        return "free", 0.0
    zones = [zone]
    if walls is not None and len(walls):
        zones += wall_zones(walls, wall_inflation)
    if max_deviation is not None:
        zones += outside_cone_zones(robot, float(np.hypot(*robot.velocity)) * params.t_h,
                                    max_deviation)
    prob = DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h,
                            tuple(zones), params.constraint)
    res = solve_deviation(prob, "exact")
    if res.mode == "free":
        return "free", 0.0
    phi_1 = res.phi if res.mode == "avoid" else None
    d = np.array([np.hypot(*(p.position - robot.position)) for p in pf])
    rel = pf[int(np.argmin(d))].position - robot.position
    phi_2: float | None = wrap_angle(math.atan2(rel[1], rel[0]) - prob.heading)
    if abs(phi_2) <= 1e-12 or (max_deviation is not None and abs(phi_2) > max_deviation):
        phi_2 = None
    if phi_1 is None and phi_2 is None:
        return "infeasible", None
    if phi_2 is None or (phi_1 is not None and abs(phi_1) <= abs(phi_2)):
        return "phi_1", float(phi_1)
    return "phi_2", float(phi_2)


class DeviationDWA:
    """DWA steered by CoMet's or Frozone's deviation (module docstring).

    Parameters
    ----------
    limits : RobotLimits
    params : CometParams
        Grouping, cohesion, freezing-zone and deviation constants.
    method : {"comet", "frozone"}
    config : DWAConfig, optional
    person_radius : float
        Body radius of a person (m).
    grouping : {"oracle", "perceived"}
        Where groups come from (CoMet only; Frozone treats everyone as an individual).
    max_deviation : float or None
        Largest ``|phi|`` (rad); None: unrestricted.
    solver : str
        Deviation solver name (``exact``).
    """

    def __init__(self, limits: RobotLimits, params: CometParams | None = None,
                 method: str = "comet", config: DWAConfig | None = None,
                 person_radius: float = 0.3, grouping: str = "oracle",
                 max_deviation: float | None = math.pi / 3, solver: str = "exact") -> None:
        if method not in ("comet", "frozone"):
            raise ValueError(f"method: must be 'comet' or 'frozone', got {method!r}")
        if grouping not in GROUPINGS:
            raise ValueError(f"grouping: must be one of {GROUPINGS}, got {grouping!r}")
        self.limits = limits
        self.params = CometParams() if params is None else params
        self.method = method
        self.config = DWAConfig() if config is None else config
        self.person_radius = person_radius
        self.grouping = grouping
        self.max_deviation = max_deviation
        self.solver = solver
        self._committed: frozenset[int] = frozenset()
        self._commit_until = -math.inf

    @classmethod
    def factory(cls, method: str):
        """A planner factory ``(context) -> DeviationDWA`` for the registry."""
        def build(ctx: PlannerContext) -> DeviationDWA:
            o = ctx.options
            return cls(ctx.limits, ctx.params, method, o.get("dwa"), ctx.person_radius,
                       o.get("grouping", "oracle"), o.get("max_deviation", math.pi / 3),
                       o.get("solver", "exact"))
        build.__name__ = f"dwa_{method}"
        return build

    def deviation(self, obs: Observation) -> tuple[str, float | None, frozenset[int]]:
        """``(mode, phi, relaxed_ids)`` for this observation."""
        robot = intended_robot(obs, self.limits.max_v)
        people: list[Person] = list(obs.people)
        if self.method == "frozone":
            mode, phi = frozone_scene_deviation(robot, people, self.params, self.max_deviation,
                                                obs.walls, self.limits.radius)
            return mode, phi, frozenset()
        groups = scene_groups(obs, self.params, self.grouping)
        problem, members, _ = comet_scene_problem(robot, groups, self.params,
                                                  self.max_deviation, obs.walls,
                                                  self.limits.radius)
        res: DeviationResult = solve_deviation(problem, self.solver)
        relaxed = frozenset(members[res.zone]) if res.mode == "fallback" else frozenset()
        return res.mode, res.phi, relaxed

    def step(self, observation: Observation) -> Command:
        mode, phi, relaxed = self.deviation(observation)
        t = observation.time
        if relaxed:                        # commit to the fallback group for t_h seconds
            self._committed, self._commit_until = relaxed, t + self.params.t_h
        elif t <= self._commit_until:
            relaxed = self._committed
        direction, cap = None, None
        if mode == "infeasible" or phi is None:
            mode, cap = "infeasible", 0.5 * self.limits.max_v
        elif mode not in ("free", "fallback"):
            direction = observation.robot.heading + phi
        cmd, _ = dwa_control(observation, self.limits, self.config, self.person_radius,
                             direction=direction, relaxed_ids=relaxed, speed_cap=cap)
        return Command(cmd.v, cmd.w, cmd.admissible,
                       mode if cmd.admissible else "frozen",
                       0.0 if phi is None or mode == "free" else float(phi))
