"""Random deviation problems and scenes shared by the core tests (import, not a fixture)."""

from __future__ import annotations

import numpy as np

from comet_opt.simulation.scenario import LinearCrowd, Scenario
from comet_opt.solvers import DeviationProblem, Zone


def standing_group(dy: float = 0.0, vx: float = 0.0) -> Scenario:
    """The ROS bridge's ``high_cohesion`` scene: three people 0.5 m apart near the straight
    line from (0, 0) to the goal (7, 0) (``dy`` shifts them sideways), standing or walking
    head-on at ``vx``; no walls."""
    P = np.array([[4.0, -0.35 + dy], [4.0, 0.45 + dy], [4.4, 0.05 + dy]])
    crowd = LinearCrowd(np.arange(1, 4), np.zeros(3, int), P - P.mean(0), P.mean(0)[None],
                        np.array([[vx, 0.0]]), np.array([5.5]), ("high",), (-1e3, 1e3),
                        (-50.0, 50.0), True)
    return Scenario("standing", 0, 3, [0.0, 0.0], [7.0, 0.0], 0.0, np.zeros((0, 2, 2)), 40.0,
                    crowd)


def random_zone(rng: np.random.Generator, center_scale: float = 3.0, cohesion=None) -> Zone:
    ctr = rng.uniform(-center_scale, center_scale, 2)
    k = int(rng.integers(3, 8))
    pts = ctr + rng.normal(0, rng.uniform(0.2, 1.5), (k, 2))
    return Zone(pts, cohesion)


def random_problem(rng: np.random.Generator, n_zones: int | None = None,
                   constraint: str | None = None, toward_goal: bool = False) -> DeviationProblem:
    n = int(rng.integers(0, 8)) if n_zones is None else n_zones
    zones = tuple(random_zone(rng, cohesion=(None if rng.random() < 0.3
                                             else float(rng.uniform(0, 10))))
                  for _ in range(n))
    c = rng.uniform(-1, 1, 2)
    g = rng.uniform(-8, 8, 2)
    if toward_goal:
        d = g - c
        v = d / np.linalg.norm(d) * rng.uniform(0.2, 1.5)
    else:
        ang = rng.uniform(-np.pi, np.pi)
        v = rng.uniform(0.2, 1.5) * np.array([np.cos(ang), np.sin(ang)])
    cap = float(rng.uniform(2, 12)) if rng.random() < 0.3 else np.inf
    return DeviationProblem(c, v, g, float(rng.uniform(0.5, 4.0)), zones,
                            constraint or ("endpoint" if rng.random() < 0.5 else "path"), cap)
