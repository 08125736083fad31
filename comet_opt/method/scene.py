"""The one scene pipeline: an observation's people -> groups -> cohesion -> freezing zones ->
the CoMet and Frozone deviation problems and their answers (SPEC §2-6).

This module is the only place that turns people into zones and deviation problems. The
command line (``comet-opt plan``), every planner (the DWA variants, the MPC, the TTC sampler),
the simulator and the ROS node call :func:`plan_scene` and keep the :class:`ScenePlan` it
returns; markers and recordings are drawn from that object, so what is shown is what drove
the command.

Steps (one-way, SPEC):

1. groups (§2): the scenario's or tracker's groups when known (``known_groups``: the paper's
   pre-assigned cohesion, computed by eqs. 7-12 where none is given), else classified from
   positions and velocities (:func:`~comet_opt.method.groups.classify_groups`);
2. cohesion (§3) per group of two or more;
3. potentially freezing groups and individuals (§4, Definition V.1);
4. their PFZs (§5, eq. 14), named ``group`` or ``individual`` zones carrying the member ids and
   the group's mean velocity;
5. when some PFZ exists: the static ``wall`` zones (each wall segment inflated into a
   rectangle, never a fallback candidate) and, with a deviation limit, the two ``cone`` zones
   beyond ``+-max_deviation`` (so that ``avoid`` looks ahead only and ``fallback`` triggers when
   the forward cone is blocked) **[choice, docs/evaluation.md]**;
6. CoMet's deviation (eqs. 15-18) with the named solver, and beside it Frozone's (eqs. 1-4) on
   the same people with the same extra zones (:mod:`comet_opt.method.frozone`).

With no walls and no limit this is exactly SPEC §6's pair of problems (``comet-opt plan``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Any

import numpy as np

from comet_opt.core.params import CometParams, check_params
from comet_opt.core.planning import KnownGroup
from comet_opt.core.problem import DeviationProblem, DeviationResult, Zone
from comet_opt.core.types import Group, Person, RobotState, check_people, check_robot
from comet_opt.solvers import solve_deviation

from .cohesion import Cohesion, cohesion_level, group_cohesion, mean_speed
from .freezing_zone import (
    group_is_potentially_freezing,
    group_zone,
    in_sensing_box,
    to_robot_frame,
)
from .frozone import FrozoneResult, frozone_deviation
from .groups import Grouping, classify_groups

__all__ = ["GroupReport", "ScenePlan", "plan_scene", "plan", "wall_zones", "cone_zones",
           "scene_groups", "FrozoneResult"]


@dataclass(frozen=True)
class GroupReport:
    """One group (or individual) of the scene with its cohesion and zone.

    ``cohesion`` is the per-feature breakdown (eqs. 8-12) when it was computed here, None for
    individuals and for known groups with a pre-assigned ``C_tot``; ``C_tot`` and ``level``
    are set for every group of two or more. ``zone_index`` indexes the CoMet problem's zones.
    """

    group: Group
    cohesion: Cohesion | None
    potentially_freezing: bool
    zone_index: int | None
    C_tot: float | None = None
    level: str | None = None

    @property
    def is_group(self) -> bool:
        return self.group.size >= 2


@dataclass
class ScenePlan:
    """Everything :func:`plan_scene` computed, stage by stage.

    Attributes
    ----------
    robot : RobotState
        The robot the problems were built for (a planner passes its *intended* velocity).
    params : CometParams
    grouping : Grouping
        Group and individual ids (known or classified).
    reports : list of GroupReport
        Groups (in grouping order), then individuals.
    problem : DeviationProblem
        CoMet's problem; its zones are named (:data:`~comet_opt.core.problem.ZONE_KINDS`).
    people : tuple of Person
        The people of the scene, sorted by id.
    extra_zones : tuple of Zone
        The wall and cone zones shared by both methods' problems.
    max_deviation : float or None
        The deviation limit the cone zones stand for.
    solver, settings
        The deviation solver (and its settings) both methods are solved with.

    :attr:`comet` (eqs. 15-18) and :attr:`frozone` (eqs. 1-4) are solved when first read, so
    a planner that acts on one of them does not pay for the other.
    """

    robot: RobotState
    params: CometParams
    grouping: Grouping
    reports: list[GroupReport]
    problem: DeviationProblem
    people: tuple[Person, ...] = ()
    extra_zones: tuple[Zone, ...] = ()
    max_deviation: float | None = None
    solver: str = "exact"
    settings: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def comet(self) -> DeviationResult:
        """CoMet's deviation (eqs. 15-18) on :attr:`problem`."""
        return solve_deviation(self.problem, self.solver, **self.settings)

    @cached_property
    def frozone(self) -> FrozoneResult:
        """Frozone's deviation (eqs. 1-4) on the same people, with the same extra zones."""
        return frozone_deviation(self.robot, self.people, self.params, self.extra_zones,
                                 self.max_deviation, self.solver, **self.settings)

    @property
    def zones(self) -> tuple[Zone, ...]:
        return self.problem.zones

    @property
    def person_zones(self) -> tuple[Zone, ...]:
        """The PFZs of groups and individuals (no walls, no cone limits)."""
        return tuple(z for z in self.zones if z.kind in ("group", "individual"))

    @property
    def fallback_zone(self) -> Zone | None:
        """The zone CoMet passes through in ``fallback`` mode, else None."""
        if self.comet.mode == "fallback" and self.comet.zone is not None:
            return self.zones[self.comet.zone]
        return None

    @property
    def relaxed_ids(self) -> frozenset[int]:
        """Members of the fallback group (whom a planner may pass among), else empty."""
        z = self.fallback_zone
        return frozenset(z.members) if z is not None else frozenset()

    def to_json(self) -> dict[str, Any]:
        groups = []
        for rep in self.reports:
            if rep.cohesion is None:
                continue
            c = rep.cohesion
            groups.append({"members": list(rep.group.ids), "C_p": c.C_p, "C_w": c.C_w,
                           "C_s": c.C_s, "C_i": c.C_i, "C_tot": c.C_tot, "level": c.level,
                           "potentially_freezing": rep.potentially_freezing,
                           "zone": rep.zone_index})
        groups.sort(key=lambda g: g["members"][0])
        return {
            "groups": groups,
            "individuals": list(self.grouping.individuals),
            "zones": [z.to_json() for z in self.zones],
            "frozone": self.frozone.to_json(),
            "comet": self.comet.to_json(),
        }


def wall_zones(walls: np.ndarray, inflation: float) -> list[Zone]:
    """Static walls as ``wall`` zones **[choice]**: each segment inflated into a rectangle by
    ``inflation`` (the robot radius), so that a deviation never points into a wall. Empty when
    there are no walls. Walls do not move: the zones of the last few wall sets are kept
    (zones are immutable), so a control loop builds them once."""
    W = np.ascontiguousarray(np.asarray(walls, float).reshape(-1, 2, 2))
    return list(_wall_zones(W.tobytes(), W.shape[0], float(inflation)))


@lru_cache(maxsize=16)
def _wall_zones(data: bytes, n: int, inflation: float) -> tuple[Zone, ...]:
    out = []
    for a, b in np.frombuffer(data, float).reshape(n, 2, 2):
        d = b - a
        L = float(np.hypot(*d))
        if L <= 0:
            continue
        d = d / L
        n = np.array([-d[1], d[0]]) * inflation
        e = d * inflation
        out.append(Zone(np.array([a - e + n, b + e + n, b + e - n, a - e - n]), None, "wall",
                        velocity=np.zeros(2)))
    return tuple(out)


def cone_zones(robot: RobotState, radius: float, max_deviation: float) -> tuple[Zone, Zone]:
    """Two ``cone`` zones that block every ``|phi| > max_deviation`` of the circle of
    ``radius``: the half-planes beyond the rays at ``+-max_deviation``, cut to a square of side
    ``4 radius``. The rays themselves lie on the zones' boundaries, so ``phi = +-max_deviation``
    stay admissible (zones are closed sets)."""
    c = robot.position
    R = 2.0 * radius
    out = []
    for side in (1.0, -1.0):
        a = robot.heading + side * max_deviation
        d = np.array([math.cos(a), math.sin(a)])           # the ray
        n = side * np.array([-d[1], d[0]])                  # outward, away from the cone
        out.append(Zone(np.array([c + R * d, c - R * d, c - R * d + R * n, c + R * d + R * n]),
                        None, "cone", velocity=np.zeros(2)))
    return out[0], out[1]


SceneGroup = tuple[Group, Cohesion | None, float | None, str | None]


def scene_groups(people: Sequence[Person], params: CometParams,
                 known_groups: Sequence[KnownGroup] | None = None
                 ) -> tuple[Grouping, list[SceneGroup]]:
    """Groups of the scene with their cohesion: ``(grouping, [(group, breakdown, C_tot,
    level)])``, groups (size >= 2) first, then individuals (all three None).

    ``known_groups`` (None: classify, SPEC §2): each known group's members that are present
    form a group when there are two or more of them; its cohesion is the pre-assigned
    ``C_tot`` or, when None, computed by eqs. 7-12; everyone else is an individual.
    """
    by_id = {p.id: p for p in people}
    speed = mean_speed(people)                  # eq. 9's frame mean, once per frame
    out: list[SceneGroup] = []
    if known_groups is None:
        grouping = classify_groups(people, params)
        for ids in grouping.groups:
            g = Group(tuple(by_id[i] for i in ids))
            coh = group_cohesion(g, people, params, frame_mean_speed=speed)
            out.append((g, coh, coh.C_tot, coh.level))
    else:
        grouped: set[int] = set()
        groups: list[tuple[int, ...]] = []
        for kg in known_groups:
            members = tuple(by_id[i] for i in kg.ids if i in by_id)
            if len(members) < 2:
                continue
            g = Group(members)
            if kg.cohesion is None:
                coh = group_cohesion(g, people, params, frame_mean_speed=speed)
                out.append((g, coh, coh.C_tot, coh.level))
            else:
                C = float(kg.cohesion)
                out.append((g, None, C, kg.level or cohesion_level(C, params)))
            grouped.update(g.ids)
            groups.append(g.ids)
        grouping = Grouping(groups, sorted(p.id for p in people if p.id not in grouped))
    out += [(Group((by_id[i],)), None, None, None) for i in grouping.individuals]
    return grouping, out


def plan_scene(robot: RobotState, people: Sequence[Person], params: CometParams | None = None,
               *, known_groups: Sequence[KnownGroup] | None = None,
               walls: np.ndarray | None = None, wall_inflation: float = 0.0,
               max_deviation: float | None = None, solver: str = "exact",
               **settings) -> ScenePlan:
    """Run the pipeline (module docstring) on one scene and return the :class:`ScenePlan`.

    Parameters
    ----------
    robot : RobotState
        Position, heading, velocity ``v_rob`` (non-zero) and goal.
    people : sequence of Person
        The people observed (results do not depend on their order).
    params : CometParams
        The method's constants (SPEC §2-6).
    known_groups : sequence of KnownGroup, optional
        Groups known to the caller (scenario ground truth, a group tracker); None classifies.
    walls : ndarray (K, 2, 2), optional
        Static wall segments, as ``wall`` zones.
    wall_inflation : float
        Half-width (m) of a wall zone around its segment (the robot radius).
    max_deviation : float or None
        Deviation limit (rad): adds the two ``cone`` zones; None gives SPEC §6's problems.
    solver : str
        Deviation solver for both methods (:func:`comet_opt.solvers.available_solvers`).
    **settings
        Passed to the solver.
    """
    robot, params = check_robot(robot), check_params(params)
    people = sorted(check_people(people), key=lambda p: p.id)   # independent of input order
    grouping, groups = scene_groups(people, params, known_groups)
    reports: list[GroupReport] = []
    zones: list[Zone] = []
    # cheap pre-filter of Definition V.1, for everyone at once (the full test checks again)
    in_box = dict(zip([p.id for p in people], in_sensing_box(to_robot_frame(
        np.array([p.position for p in people]).reshape(-1, 2), robot), params).tolist(),
        strict=True))
    for g, breakdown, C_tot, level in groups:
        pf = any(in_box[i] for i in g.ids) and group_is_potentially_freezing(robot, g, params)
        zi = None
        if pf:
            zi = len(zones)
            zones.append(group_zone(g, params, C_tot))
        reports.append(GroupReport(g, breakdown, pf, zi, C_tot, level))
    extra: list[Zone] = []
    if walls is not None and len(walls):
        extra += wall_zones(walls, wall_inflation)
    if max_deviation is not None:
        extra += cone_zones(robot, float(np.hypot(*robot.velocity)) * params.t_h, max_deviation)
    problem = DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h,
                               tuple(zones + extra) if zones else (), params.constraint,
                               params.fallback_max_cohesion)
    return ScenePlan(robot, params, grouping, reports, problem, tuple(people), tuple(extra),
                     max_deviation, solver, dict(settings))


def plan(robot: RobotState, people: Sequence[Person], params: CometParams | None = None,
         solver: str = "exact", **settings) -> ScenePlan:
    """CoMet and Frozone on one scene as SPEC §6 states them (no walls, no deviation limit,
    groups classified): what ``comet-opt plan`` prints."""
    return plan_scene(robot, people, params, solver=solver, **settings)
