"""Crowd simulation for the evaluation: scenarios, crowd motion models and the trial loop.

Scenarios (:mod:`.scenario`): ``corridor`` (the paper's Table III), ``open`` (its Fig. 4),
``reactive`` (``pysocialforce``) and ``replay`` (ETH, Hotel, zara01), each seeded and saved to or
loaded from JSON. :func:`run_trial` runs one planner on one scenario (:mod:`.simulator`).
"""

from .scenario import (
    REPLAY_SEQUENCES,
    SCENARIOS,
    Scenario,
    corridor,
    load_scenario,
    make_scenario,
    open_field,
    reactive,
    replay,
    save_scenario,
    wall_of_people,
)
from .simulator import SimConfig, Trajectory, run_trial, scenario_groups

__all__ = ["REPLAY_SEQUENCES", "SCENARIOS", "Scenario", "corridor", "load_scenario",
           "make_scenario", "open_field", "reactive", "replay", "save_scenario",
           "wall_of_people", "SimConfig", "Trajectory", "run_trial", "scenario_groups"]
