"""The Frozone baseline (eqs. 1-4, SPEC §6): ``phi_froz``, the smaller of ``phi_1`` and
``phi_2``, on the Frozone PFZ of every potentially freezing person.

The same extra zones as CoMet's problem can be given (static walls, the two half-planes beyond
the deviation limit; :mod:`comet_opt.method.scene` builds them), so that both methods share
``t_h``, the constraint, the inflation, the sensing box, the walls and the limit; ``phi_2``
(towards the nearest potentially freezing person) is then taken only within the limit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from comet_opt.core.params import CometParams, check_params
from comet_opt.core.problem import DeviationProblem, DeviationResult, Zone
from comet_opt.core.types import Person, RobotState, check_people, check_robot, wrap_angle
from comet_opt.solvers import solve_deviation

from .freezing_zone import frozone_zone, potentially_freezing_people

__all__ = ["FrozoneResult", "FROZONE_MODES", "frozone_deviation"]

FROZONE_MODES = ("free", "phi_1", "phi_2", "infeasible")


@dataclass
class FrozoneResult:
    """Frozone's answer (SPEC §6): ``mode`` is free, phi_1, phi_2 or infeasible.

    ``zone`` is the Frozone PFZ (None when nobody is potentially freezing), ``problem`` the
    deviation problem ``phi_1`` was solved on (the PFZ plus any wall and cone zones) and
    ``avoid`` its solution; ``nearest_id`` names the person ``phi_2`` points at.
    """

    mode: str
    phi: float | None
    phi_1: float | None
    phi_2: float | None
    zone: Zone | None
    nearest_id: int | None = None
    avoid: DeviationResult | None = None
    problem: DeviationProblem | None = None

    def to_json(self) -> dict[str, Any]:
        return {"mode": self.mode, "phi": self.phi, "phi_1": self.phi_1, "phi_2": self.phi_2}


def frozone_deviation(robot: RobotState, people: Sequence[Person], params: CometParams,
                      extra_zones: Sequence[Zone] = (), max_deviation: float | None = None,
                      solver: str = "exact", **settings) -> FrozoneResult:
    """Frozone (eqs. 1-4): ``phi_froz`` is the smaller of ``phi_1`` and ``phi_2`` (SPEC §6).

    Parameters
    ----------
    robot : RobotState
        Position, heading, velocity ``v_rob`` and goal.
    people : sequence of Person
        Everyone observed (the order does not matter).
    params : CometParams
        The method's constants (``t_h``, sensing box, inflation, constraint).
    extra_zones : sequence of Zone
        Walls and cone limits added to ``phi_1``'s problem beside the Frozone PFZ.
    max_deviation : float or None
        ``phi_2`` is taken only when ``|phi_2| <= max_deviation`` (rad).
    solver : str
        Deviation solver for ``phi_1`` (``exact``).
    **settings
        Passed to the solver.
    """
    robot, params = check_robot(robot), check_params(params)
    pf = potentially_freezing_people(robot, sorted(check_people(people), key=lambda p: p.id),
                                     params)
    zone = frozone_zone(pf, params)
    if zone is None:
        return FrozoneResult("free", 0.0, None, None, None)
    prob = DeviationProblem(robot.position, robot.velocity, robot.goal, params.t_h,
                            (zone, *extra_zones), params.constraint)
    res = solve_deviation(prob, solver, **settings)
    if res.mode == "free":
        return FrozoneResult("free", 0.0, None, None, zone, avoid=res, problem=prob)
    phi_1 = res.phi if res.mode == "avoid" else None
    d = np.array([np.hypot(*(p.position - robot.position)) for p in pf])
    nearest = pf[int(np.argmin(d))]
    rel = nearest.position - robot.position
    phi_2: float | None = wrap_angle(math.atan2(rel[1], rel[0]) - prob.heading)
    if abs(phi_2) <= 1e-12 or (max_deviation is not None and abs(phi_2) > max_deviation):
        phi_2 = None
    if phi_1 is None and phi_2 is None:
        return FrozoneResult("infeasible", None, None, None, zone, nearest.id, res, prob)
    if phi_2 is None or (phi_1 is not None and abs(phi_1) <= abs(phi_2)):
        return FrozoneResult("phi_1", float(phi_1), phi_1, phi_2, zone, nearest.id, res, prob)
    return FrozoneResult("phi_2", float(phi_2), phi_1, phi_2, zone, nearest.id, res, prob)
