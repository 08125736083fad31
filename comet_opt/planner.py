"""The CoMet and Frozone deviation planners on one scene, and the Proposition 1 check.

``plan(robot, people, params)`` runs the whole one-way pipeline of SPEC: people -> groups
(§2) -> cohesion (§3) -> potentially freezing groups (§4) -> group PFZs (§5) -> CoMet deviation
(§6), and beside it the Frozone baseline (eqs. 1-4) on the same people.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comet_opt.solvers import solve_deviation
from comet_opt.solvers.problem import DeviationProblem, DeviationResult, Zone, wrap_angle

from .cohesion import Cohesion, group_cohesion
from .freezing_zone import (
    frozone_zone,
    group_is_potentially_freezing,
    group_zone,
    potentially_freezing_people,
)
from .groups import Grouping, classify_groups
from .params import CometParams
from .types import Group, Person, RobotState

__all__ = ["GroupReport", "FrozoneResult", "ScenePlan", "Prop1Check", "comet_zones",
           "comet_deviation", "frozone_deviation", "plan", "check_proposition1"]


@dataclass(frozen=True)
class GroupReport:
    """One group (or individual) of the scene with its cohesion and zone."""

    group: Group
    cohesion: Cohesion | None          # None for individuals
    potentially_freezing: bool
    zone_index: int | None             # index into the CoMet problem's zones


@dataclass
class FrozoneResult:
    """Frozone's answer (SPEC §6): ``mode`` is free, phi_1, phi_2 or infeasible."""

    mode: str
    phi: float | None
    phi_1: float | None
    phi_2: float | None
    zone: Zone | None
    nearest_id: int | None = None
    avoid: DeviationResult | None = None

    def to_json(self) -> dict[str, Any]:
        return {"mode": self.mode, "phi": self.phi, "phi_1": self.phi_1, "phi_2": self.phi_2}


@dataclass
class ScenePlan:
    """Everything ``plan`` computed, stage by stage."""

    robot: RobotState
    params: CometParams
    grouping: Grouping
    reports: list[GroupReport]
    problem: DeviationProblem
    comet: DeviationResult
    frozone: FrozoneResult
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def zones(self) -> tuple[Zone, ...]:
        return self.problem.zones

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


def _reports(robot: RobotState, people: Sequence[Person], grouping: Grouping,
             params: CometParams) -> tuple[list[GroupReport], list[Zone]]:
    reports, zones = [], []
    by_id = {p.id: p for p in people}
    for ids in grouping.groups:
        g = Group(tuple(by_id[i] for i in ids))
        coh = group_cohesion(g, people, params)
        pf = group_is_potentially_freezing(robot, g, params)
        zi = None
        if pf:
            zi = len(zones)
            zones.append(group_zone(g, params, coh.C_tot))
        reports.append(GroupReport(g, coh, pf, zi))
    for i in grouping.individuals:
        g = Group((by_id[i],))
        pf = group_is_potentially_freezing(robot, g, params)
        zi = None
        if pf:
            zi = len(zones)
            zones.append(group_zone(g, params, None))
        reports.append(GroupReport(g, None, pf, zi))
    return reports, zones


def comet_zones(robot: RobotState, people: Sequence[Person], params: CometParams,
                grouping: Grouping | None = None) -> list[Zone]:
    """The group PFZs of every potentially freezing group and individual (eq. 14)."""
    grouping = classify_groups(people, params) if grouping is None else grouping
    return _reports(robot, people, grouping, params)[1]


def _problem(robot: RobotState, zones: Sequence[Zone], params: CometParams) -> DeviationProblem:
    return DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h,
                            tuple(zones), params.constraint, params.fallback_max_cohesion)


def comet_deviation(robot: RobotState, people: Sequence[Person], params: CometParams,
                    solver: str = "exact", **settings) -> DeviationResult:
    """CoMet's deviation (eqs. 15-18) for one scene."""
    return solve_deviation(_problem(robot, comet_zones(robot, people, params), params),
                           solver, **settings)


def frozone_deviation(robot: RobotState, people: Sequence[Person],
                      params: CometParams) -> FrozoneResult:
    """Frozone (eqs. 1-4): ``phi_froz`` is the smaller of ``phi_1`` and ``phi_2`` (SPEC §6)."""
    pf = potentially_freezing_people(robot, sorted(people, key=lambda p: p.id), params)
    zone = frozone_zone(pf, params)
    if zone is None:
        return FrozoneResult("free", 0.0, None, None, None)
    prob = DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h, (zone,),
                            params.constraint)
    res = solve_deviation(prob, "exact")
    if res.mode == "free":
        return FrozoneResult("free", 0.0, None, None, zone, avoid=res)
    phi_1 = res.phi if res.mode == "avoid" else None
    d = np.array([np.hypot(*(p.position - robot.position)) for p in pf])
    nearest = pf[int(np.argmin(d))]
    rel = nearest.position - robot.position
    phi_2 = wrap_angle(math.atan2(rel[1], rel[0]) - prob.heading)
    if abs(phi_2) <= 1e-12:
        phi_2 = None
    if phi_1 is None and phi_2 is None:
        return FrozoneResult("infeasible", None, None, None, zone, nearest.id, res)
    if phi_2 is None or (phi_1 is not None and abs(phi_1) <= abs(phi_2)):
        return FrozoneResult("phi_1", phi_1, phi_1, phi_2, zone, nearest.id, res)
    return FrozoneResult("phi_2", phi_2, phi_1, phi_2, zone, nearest.id, res)


def plan(robot: RobotState, people: Sequence[Person], params: CometParams | None = None,
         solver: str = "exact", **settings) -> ScenePlan:
    """Run CoMet and Frozone on one scene."""
    params = CometParams() if params is None else params
    people = sorted(people, key=lambda p: p.id)      # results independent of input order
    grouping = classify_groups(people, params)
    reports, zones = _reports(robot, people, grouping, params)
    problem = _problem(robot, zones, params)
    comet = solve_deviation(problem, solver, **settings)
    froz = frozone_deviation(robot, people, params)
    return ScenePlan(robot, params, grouping, reports, problem, comet, froz)


@dataclass
class Prop1Check:
    """Proposition 1 on one scene (SPEC §6): each item true/false, or None if not applicable."""

    premise: bool
    comet_le_phi1: bool | None
    comet_le_froz: bool | None
    phi_com: float | None
    phi_1: float | None
    phi_froz: float | None

    @property
    def counterexample(self) -> bool:
        """True when the premise holds and a comparison the proof implies fails."""
        return self.premise and self.comet_le_phi1 is False

    def to_json(self) -> dict[str, Any]:
        return {"premise": self.premise, "comet_le_phi1": self.comet_le_phi1,
                "comet_le_froz": self.comet_le_froz, "phi_com": self.phi_com,
                "phi_1": self.phi_1, "phi_froz": self.phi_froz,
                "counterexample": self.counterexample}


def check_proposition1(scene: ScenePlan, tol: float = 1e-9) -> Prop1Check:
    """Check the premise (every group PFZ inside the Frozone PFZ) and both comparisons."""
    fz = scene.frozone.zone
    if fz is None or not fz.has_interior:
        premise = len(scene.zones) == 0
    else:
        grown = fz.shape.buffer(1e-9 * max(1.0, scene.problem.scale), join_style="mitre")
        premise = all(grown.contains(z.shape) for z in scene.zones)
    com = scene.comet
    phi_com = com.phi
    phi_1 = scene.frozone.phi_1
    le1 = None
    if com.mode == "avoid" and phi_1 is not None:
        le1 = abs(phi_com) <= abs(phi_1) + tol
    lef = None
    if com.found and scene.frozone.phi is not None:
        lef = abs(phi_com) <= abs(scene.frozone.phi) + tol
    return Prop1Check(premise, le1, lef, phi_com, phi_1, scene.frozone.phi)
