"""Scenarios, crowd models and the simulator loop: reproducibility, replay fidelity, sanity."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
from scenes import standing_group

from comet_opt.core.params import CometParams
from comet_opt.datasets import read_obsmat
from comet_opt.evaluation.metrics import trial_metrics
from comet_opt.evaluation.trials import SIM_PARAMS
from comet_opt.models.profiles import PROFILES, get_profile
from comet_opt.planners import BUILTIN_PLANNERS, PlannerContext, make_planner
from comet_opt.simulation import (
    corridor,
    load_scenario,
    open_field,
    reactive,
    replay,
    run_trial,
    save_scenario,
    wall_of_people,
)
from comet_opt.simulation.crowd import ReplayCrowdModel, build_crowd, linear_state

LIMITS = get_profile("turtlebot2")
PARAMS = CometParams(**SIM_PARAMS)


def _ctx() -> PlannerContext:
    return PlannerContext(LIMITS, 0.2, PARAMS)


@pytest.mark.parametrize("make", [lambda: corridor(30, 7), lambda: open_field(20, 3),
                                  lambda: reactive(15, 2)])
def test_generated_scenarios_are_seeded_and_round_trip_through_json(make, tmp_path):
    a, b = make(), make()
    assert a.to_json() == b.to_json()
    path = save_scenario(a, tmp_path / "s.json")
    c = load_scenario(path)
    assert c.to_json() == a.to_json()
    assert not list(tmp_path.glob(".*tmp"))          # written atomically


def test_different_seeds_give_different_crowds_with_the_requested_size():
    a, b = corridor(40, 0), corridor(40, 1)
    assert a.crowd.ids.size == b.crowd.ids.size == 40
    assert not np.allclose(a.crowd.centre[:3], b.crowd.centre[:3])
    sizes = np.bincount(a.crowd.group)
    assert sizes.min() >= 1 and sizes.max() <= 5


def test_corridor_groups_stay_between_the_walls_and_keep_their_formation():
    sc = corridor(50, 4)
    half = sc.walls[1, 0, 1]
    for t in (0.0, 7.3, 31.9, 59.0):
        P, V = linear_state(sc.crowd, t)
        assert np.all(np.abs(P[:, 1]) <= half - 0.3 + 1e-9)
        # members of a group share its velocity and keep their offsets
        g = sc.crowd.group
        for k in np.unique(g):
            m = g == k
            assert np.allclose(V[m], V[m][0])
            rel = P[m] - P[m].mean(axis=0)
            assert np.allclose(rel, sc.crowd.offset[m] - sc.crowd.offset[m].mean(axis=0))


def test_bad_scenario_json_names_the_field(tmp_path):
    d = corridor(5, 0).to_json()
    del d["goal"]
    with pytest.raises(ValueError, match="scenario.goal"):
        from comet_opt.simulation.scenario import Scenario

        Scenario.from_json(d)
    d = corridor(5, 0).to_json()
    d["crowd"]["kind"] = "teleport"
    with pytest.raises(ValueError, match="crowd.kind"):
        Scenario.from_json(d)


@pytest.mark.parametrize("sequence", ["eth", "zara01"])
def test_replayed_crowd_matches_the_recording_at_recorded_times(sequence, data_dir):
    sc = replay(sequence, 3, data_dir, duration=20.0)
    folder = {"eth": "eth/seq_eth", "zara01": "ucy/zara01"}[sequence]
    tr = read_obsmat(Path(data_dir) / folder / "obsmat.txt")
    model = ReplayCrowdModel(sc.crowd)
    checked = 0
    for k in np.flatnonzero((tr.times >= sc.crowd.t0) & (tr.times <= sc.crowd.t0 + 20.0))[::3]:
        P, V = model.state_at(float(tr.times[k] - sc.crowd.t0))
        slot = {int(i): j for j, i in enumerate(model.ids)}
        for p in tr.people(int(k)):
            j = slot[p.id]
            np.testing.assert_allclose(P[j], p.position, atol=1e-9)
            np.testing.assert_allclose(V[j], p.velocity, atol=1e-9)
            checked += 1
        present = set(tr.ids_at(int(k)).tolist())
        absent = [j for i, j in slot.items() if i not in present]
        assert np.all(np.isnan(P[absent]))
    assert checked > 20
    # annotated groups among the replayed people are handed to the planners
    assert len(sc.crowd.groups) >= 1


def test_replay_interpolates_linearly_between_samples(data_dir):
    sc = replay("hotel", 0, data_dir, duration=10.0)
    c = sc.crowd
    pid = int(np.bincount(c.pid).argmax())
    rows = np.flatnonzero(c.pid == pid)
    rows = rows[np.argsort(c.time[rows])]
    a, b = rows[0], rows[1]
    model = ReplayCrowdModel(c)
    j = int(np.flatnonzero(model.ids == pid)[0])
    tm = 0.25 * c.time[a] + 0.75 * c.time[b]
    P, _ = model.state_at(float(tm))
    np.testing.assert_allclose(P[j], 0.25 * c.position[a] + 0.75 * c.position[b], atol=1e-9)


@pytest.mark.parametrize("planner", BUILTIN_PLANNERS)
def test_empty_corridor_every_planner_goes_straight_to_the_goal(planner):
    sc = corridor(0, 0)
    tr = run_trial(sc, make_planner(planner, _ctx()), LIMITS, planner_name=planner)
    m = trial_metrics(tr)
    assert m["success"] and not m["collision"] and not m["frozen"]
    assert 0.95 <= m["path_length_norm"] <= 1.02
    assert m["avg_deviation_deg"] < 1.0
    assert m["freeze_events"] == 0


def test_wall_of_people_dwa_freezes_and_comet_passes_through_the_low_cohesion_group():
    # a standing wall: a walking one of non-reacting people moves past the robot whatever it
    # does, so only a standing one tells a planner that halts from one that goes through
    sc = wall_of_people(members=4, spacing=1.4, walking=0.0, cohesion=1.5)
    dwa = trial_metrics(run_trial(sc, make_planner("dwa", _ctx()), LIMITS))
    tr = run_trial(sc, make_planner("dwa-comet", _ctx()), LIMITS)
    comet = trial_metrics(tr)
    assert dwa["frozen"] and dwa["freeze_events"] >= 1
    assert comet["success"] and not comet["frozen"] and not comet["collision"]
    assert comet["fallback_steps"] >= 1
    assert comet["intrusions_low"] >= 1                 # it went through the group


def test_comet_with_a_cohesion_cap_never_picks_a_high_cohesion_group_as_fallback():
    sc = wall_of_people(members=4, spacing=1.4, walking=0.0, cohesion=7.0)
    ctx = PlannerContext(LIMITS, 0.2, PARAMS.with_(fallback_max_cohesion=PARAMS.tau_low))
    m = trial_metrics(run_trial(sc, make_planner("dwa-comet", ctx), LIMITS))
    # no candidate group: no fallback, and the robot freezes in front of the wall like DWA
    assert m["fallback_steps"] == 0 and m["frozen"]


def test_reactive_pedestrians_see_the_robot(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    sc = reactive(0, 0)
    from comet_opt.simulation.scenario import Scenario, SocialForceCrowd

    # one person walking straight at a robot that stands still at the origin
    crowd = SocialForceCrowd(np.array([1]), np.array([[4.0, 0.02]]), np.array([[-1.0, 0.0]]),
                             np.array([[-6.0, 0.02]]), (), (), ())
    sc = Scenario("reactive", 0, 1, [0.0, 0.0], [0.0, 0.0], 0.0, sc.walls, 10.0, crowd)
    model = build_crowd(sc, 0.2)
    lateral = 0.0
    for _ in range(40):
        model.advance(0.2, np.zeros(2), np.zeros(2))
        P, _ = model.observe()
        lateral = max(lateral, abs(P[0, 1] - 0.02))
        assert math.hypot(*P[0]) > 0.3                  # never walks through the robot
    assert lateral > 0.2
    assert root.level == level and root.handlers == handlers
    assert not (tmp_path / "file.log").exists()


@pytest.mark.parametrize("profile", sorted(PROFILES))
@pytest.mark.parametrize("planner", ["dwa", "dwa-frozone", "dwa-comet", "ttc", "ttc-frozone",
                                     "ttc-comet"])
@pytest.mark.parametrize("dy", [0.0, 0.2, -0.3])
def test_no_stall_in_front_of_a_standing_group_with_the_spec_defaults(planner, dy, profile):
    # The ROS helper's bug: with SPEC's default constants (t_h 1 s, endpoint, inflation 0.5,
    # sensing_x_min 0.5) dwa-comet stopped 0.3 m short of the group's margin and stayed there
    # (plain DWA too). With the straight-line distance as its progress term DWA still stopped
    # at the social margin on the TurtleBot 3/4 profiles (and on the TurtleBot 2 in front of
    # the group, dy = 0): standing still and turning aside scored the same. The navigation
    # function round the standing people makes stepping aside progress.
    robot = PROFILES[profile]
    options = {} if planner in ("dwa", "ttc") else {"grouping": "perceived",
                                                    "max_deviation": math.pi / 2}
    ctx = PlannerContext(robot, 0.2, CometParams(), options=options)
    tr = run_trial(standing_group(dy), make_planner(planner, ctx), robot)
    m = trial_metrics(tr)
    assert m["success"] and not m["frozen"] and not m["collision"]
    assert m["min_distance"] >= 0.2                   # the social margin, less sampling
    assert m["time_to_goal"] < 7.0 / robot.max_v + 10.0
