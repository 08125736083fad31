"""The reactive crowds (ORCA and social force): people do not overlap, walk round a robot that
stands still, keep walking to their goals, are seeded and round-trip through JSON."""

from __future__ import annotations

import dataclasses
import doctest
import math

import numpy as np
import pytest

from comet_opt.core.planning import Command
from comet_opt.evaluation import metrics
from comet_opt.evaluation.metrics import crowd_overlap, min_gap
from comet_opt.models.profiles import get_profile
from comet_opt.simulation import load_scenario, make_scenario, run_trial, save_scenario
from comet_opt.simulation.crowd import (
    BodySocialForce,
    BodySocialForceCrowdModel,
    OrcaCrowdModel,
    WallForce,
    build_crowd,
    import_pysocialforce,
)
from comet_opt.simulation.scenario import (
    OrcaCrowd,
    OrcaParams,
    Scenario,
    SocialForceCrowd,
    SocialForceParams,
    reactive,
    reactive_sfm,
)

LIMITS = get_profile("turtlebot2")
R_PERSON = 0.3
CONTACT = LIMITS.radius + R_PERSON

# the small version of the stand-still check: 3 seeds, 20 people, 30 s (the full one, 20
# seeds x 30 people x 60 s, is benchmarks/bench_crowds.py)
SEEDS, PEDS, SECONDS = (0, 1, 2), 20, 30.0

BUILDERS = {
    "reactive": lambda n, s, T, **kw: reactive(n, s, time_limit=T, orca=OrcaParams(**kw)),
    "reactive-sfm": lambda n, s, T, **kw: reactive_sfm(
        n, s, time_limit=T, social_force=SocialForceParams(**kw)),
}
# settings known to be overlap-prone, to show that the same check fails on them
OVERLAP_PRONE = {
    "reactive": {"max_neighbors": 1, "time_horizon": 0.2, "margin": 0.0},
    "reactive-sfm": {"body_factor": 0.0, "contact_stiffness": 0.0, "social_factor": 2.0},
}


class StandStill:
    def step(self, observation) -> Command:
        return Command(0.0, 0.0, True, "stand")


def _stand_still(sc: Scenario):
    return run_trial(sc, StandStill(), LIMITS, planner_name="stand-still")


def _check(name: str, **kw) -> tuple[float, float, float]:
    """(mean crowd_overlap, its max, share of trials in which the robot was touched)."""
    ov, touched = [], []
    for s in SEEDS:
        tr = _stand_still(BUILDERS[name](PEDS, s, SECONDS, **kw))
        ov.append(crowd_overlap(tr.position, tr.people_position, R_PERSON))
        touched.append(min_gap(tr.position, tr.people_position, CONTACT) < 0.0)
    return float(np.mean(ov)), float(np.max(ov)), float(np.mean(touched))


# -- crowd_overlap --------------------------------------------------------------------------

def test_crowd_overlap_doctest():
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner()
    for t in finder.find(metrics.crowd_overlap, "crowd_overlap", globs=vars(metrics)):
        runner.run(t)
    assert runner.failures == 0 and runner.tries >= 1


def test_crowd_overlap_counts_pairs_near_the_robot_only():
    R = np.zeros((4, 2))
    P = np.full((4, 3, 2), np.nan)
    P[0, :2] = [[1.0, 0.0], [1.59, 0.0]]        # overlap, one within 3 m -> counts
    P[1, :2] = [[1.0, 0.0], [1.6, 0.0]]         # exactly touching (2 r) -> not an overlap
    P[2, :2] = [[5.0, 0.0], [5.3, 0.0]]         # overlap, both 5 m away -> not near
    P[3] = [[2.9, 0.0], [3.4, 0.0], [np.nan, 0.0]]  # one near, the other beyond 3 m: counts
    assert crowd_overlap(R, P, 0.3) == pytest.approx(2 / 4)
    assert crowd_overlap(R, P, 0.3, near=math.inf) == pytest.approx(3 / 4)
    assert crowd_overlap(R, P[:, :1], 0.3) == 0.0           # one person cannot overlap
    assert math.isnan(crowd_overlap(np.zeros((0, 2)), np.zeros((0, 3, 2)), 0.3))


# -- the two checks, small ------------------------------------------------------------------

@pytest.mark.parametrize("name", ["reactive", "reactive-sfm"])
def test_people_do_not_overlap_and_walk_round_a_robot_that_stands_still(name):
    mean_ov, max_ov, touched = _check(name)
    assert mean_ov <= 0.01 and max_ov <= 0.02
    assert touched == 0.0                    # <= 5 % of 3 trials


@pytest.mark.parametrize("name", ["reactive", "reactive-sfm"])
def test_the_same_check_fails_on_an_overlap_prone_setting(name):
    mean_ov, _, touched = _check(name, **OVERLAP_PRONE[name])
    assert mean_ov > 0.01 and touched > 0.05


def test_the_first_pysocialforce_setting_fails_the_touch_check():
    touched = []
    for s in SEEDS:
        sc = reactive_sfm(PEDS, s, time_limit=SECONDS)
        sc = dataclasses.replace(sc, crowd=dataclasses.replace(sc.crowd, params=None,
                                                               entry=None))
        tr = _stand_still(sc)
        touched.append(min_gap(tr.position, tr.people_position, CONTACT) < 0.0)
    assert np.mean(touched) > 0.05


# -- a standing robot is walked round -------------------------------------------------------

def _head_on(model_kind: str, members: int = 1, walls: bool = True) -> Scenario:
    """``members`` people abreast (0.9 m apart) walking at 1 m/s straight at a robot standing
    at the origin, goals 30 m behind it, in a 6 m wide corridor."""
    y = (np.arange(members) - (members - 1) / 2) * 0.9 + 0.02
    P = np.stack([np.full(members, 6.0), y], 1)
    V = np.tile([-1.0, 0.0], (members, 1))
    G = np.stack([np.full(members, -30.0), y], 1)
    ids = np.arange(1, members + 1)
    groups = (tuple(int(i) for i in ids),) if members > 1 else ()
    coh = (3.0,) if members > 1 else ()
    lev = ("medium",) if members > 1 else ()
    if model_kind == "orca":
        crowd = OrcaCrowd(ids, P, V, G, groups, coh, lev, entry=None,
                          params=OrcaParams(respawn=False))
    else:
        crowd = SocialForceCrowd(ids, P, V, G, groups, coh, lev, entry=None,
                                 params=SocialForceParams(respawn=False))
    W = np.array([[[-12.0, -3.0], [12.0, -3.0]], [[-12.0, 3.0], [12.0, 3.0]]])
    return Scenario("head-on", 0, members, [0.0, 0.0], [20.0, 0.0], 0.0,
                    W if walls else np.zeros((0, 2, 2)), 20.0, crowd)


@pytest.mark.parametrize("kind", ["orca", "sfm"])
@pytest.mark.parametrize("members", [1, 3])
def test_people_walking_straight_at_a_standing_robot_go_round_it_and_on(kind, members):
    tr = _stand_still(_head_on(kind, members))
    P = tr.people_position
    assert min_gap(tr.position, P, CONTACT) > 0.0               # never touched
    assert crowd_overlap(tr.position, P, R_PERSON, near=math.inf) == 0.0
    assert np.all(P[-1, :, 0] < -3.0)                           # all past the robot
    assert np.max(np.abs(P[:, :, 1] - P[0, :, 1])) > 0.2        # by stepping aside
    if members > 1:                                             # and together again
        spread = np.hypot(*(P[-1] - P[-1].mean(0)).T).max()
        assert spread < 2.0 * np.hypot(*(P[0] - P[0].mean(0)).T).max()


def test_the_robot_is_seen_with_its_real_radius():
    sc = _head_on("orca")
    model = build_crowd(sc, 0.2, R_PERSON, robot_radius=0.177)
    p = sc.crowd.params
    assert model.sim.get_agent_radius(model.robot_agent) == pytest.approx(0.177 + p.margin)
    assert model.sim.get_agent_radius(0) == pytest.approx(R_PERSON + p.margin)
    sfm = build_crowd(_head_on("sfm"), 0.2, R_PERSON, robot_radius=0.177)
    social = next(f for f in sfm.forces if isinstance(f, BodySocialForce))
    assert social.radius[-1] == pytest.approx(0.177)
    # a bigger robot is given a wider berth: centre distances grow by about the difference
    # in radius (ORCA keeps the same 2 x margin between the surfaces), no contact either way
    for kind in ("orca", "sfm"):
        centre, surface = [], []
        for radius in (0.177, 0.5):
            limits = dataclasses.replace(LIMITS, radius=radius)
            tr = run_trial(_head_on(kind), StandStill(), limits)
            centre.append(min_gap(tr.position, tr.people_position, 0.0))
            surface.append(min_gap(tr.position, tr.people_position, radius + R_PERSON))
        assert centre[1] > centre[0] + 0.15 and min(surface) > 0.05


def test_reactive_crowds_need_the_robot_radius():
    with pytest.raises(ValueError, match="robot_radius"):
        build_crowd(reactive(5, 0), 0.2, R_PERSON)
    with pytest.raises(ValueError, match="robot_radius"):
        build_crowd(reactive_sfm(5, 0), 0.2, R_PERSON)


def test_people_see_the_robot_move():
    # a robot driving at 0.5 m/s towards a person walking at it: the person steps aside
    # earlier than for a standing robot
    class Drive:
        def step(self, observation) -> Command:
            return Command(0.5, 0.0)

    for kind in ("orca", "sfm"):
        sc = _head_on(kind)
        first = []
        for planner in (StandStill(), Drive()):
            tr = run_trial(dataclasses.replace(sc, goal=np.array([20.0, 0.0])), planner,
                           LIMITS)
            side = np.abs(tr.people_position[:, 0, 1] - 0.02) > 0.05
            first.append(float(tr.people_position[np.argmax(side), 0, 0]
                               - tr.position[np.argmax(side), 0]))
        assert first[1] > first[0]           # farther from the robot when it starts to turn


# -- people keep walking to their goals -----------------------------------------------------

@pytest.mark.parametrize("name", ["reactive", "reactive-sfm"])
def test_people_reach_their_goals_and_walk_on(name):
    sc = BUILDERS[name](20, 3, 60.0)
    model = build_crowd(sc, 0.2, R_PERSON, robot_radius=LIMITS.radius)
    pref = np.hypot(*sc.crowd.velocity.T)
    walking = pref > 0
    speeds = []
    for _ in range(300):
        model.advance(0.2, sc.start, np.zeros(2))
        _, V = model.observe()
        speeds.append(np.hypot(*V.T))
    S = np.asarray(speeds)
    arrivals = model.legs.arrivals[walking]
    assert np.mean(arrivals >= 1) >= 0.6     # most walkers arrived within 60 s
    assert arrivals.max() >= 2               # and, re-entered, arrived again
    late = np.nanmean(S[-50:][:, walking] / pref[walking])
    assert late > 0.6                        # still walking at the end (no jam)
    P, _ = model.observe()
    assert np.all(np.isnan(P[~model.legs.present]))


@pytest.mark.parametrize("kind", ["orca", "sfm"])
def test_an_arrived_person_re_enters_at_the_other_end(kind):
    ids = np.array([1])
    P, V, G = np.array([[8.0, 1.0]]), np.array([[1.0, 0.0]]), np.array([[10.0, 1.0]])
    E = np.array([[-5.0, 1.0]])
    if kind == "orca":
        crowd = OrcaCrowd(ids, P, V, G, (), (), (), entry=E)
    else:
        crowd = SocialForceCrowd(ids, P, V, G, (), (), (), entry=E, params=SocialForceParams())
    sc = Scenario("one", 0, 1, [0.0, -3.0], [20.0, -3.0], 0.0, np.zeros((0, 2, 2)), 30.0,
                  crowd)
    model = build_crowd(sc, 0.2, R_PERSON, robot_radius=LIMITS.radius)
    xs = []
    for _ in range(30):
        model.advance(0.2, sc.start, np.zeros(2))
        xs.append(model.observe()[0][0, 0])
    xs = np.asarray(xs)
    jump = int(np.argmax(np.diff(xs) < -5.0)) + 1
    assert model.legs.arrivals[0] == 1
    assert xs[jump - 1] > 9.0 and xs[jump] == pytest.approx(-5.0, abs=0.3)
    assert xs[-1] > xs[jump] + 1.0           # and walks on towards the goal


# -- determinism, JSON ----------------------------------------------------------------------

@pytest.mark.parametrize("name", ["reactive", "reactive-sfm"])
def test_same_seed_same_trajectory(name):
    from comet_opt.core.params import CometParams
    from comet_opt.planners import PlannerContext, make_planner

    def run(seed):
        ctx = PlannerContext(LIMITS, 0.2, CometParams(t_h=3.0, constraint="path"))
        return run_trial(BUILDERS[name](15, seed, 15.0), make_planner("dwa", ctx), LIMITS)

    a, b, c = run(4), run(4), run(5)
    assert np.array_equal(a.people_position, b.people_position, equal_nan=True)
    assert np.array_equal(a.position, b.position)
    assert not np.array_equal(a.people_position[:5], c.people_position[:5], equal_nan=True)


@pytest.mark.parametrize("name", ["reactive", "reactive-sfm"])
def test_reactive_scenarios_round_trip_through_json(name, tmp_path):
    kw = {"cohesion_gain": 0.7, "respawn": False} if name == "reactive" else \
        {"substeps": 2, "robot_factor": 1.5}
    sc = BUILDERS[name](12, 6, 10.0, **kw)
    assert make_scenario(name, 12, 6).to_json()["crowd"]["kind"] == \
        {"reactive": "orca", "reactive-sfm": "social_force"}[name]
    back = load_scenario(save_scenario(sc, tmp_path / "s.json"))
    assert back.to_json() == sc.to_json()
    assert type(back.crowd) is type(sc.crowd) and back.crowd.params == sc.crowd.params
    a, b = _stand_still(sc), _stand_still(back)
    assert np.array_equal(a.people_position, b.people_position, equal_nan=True)


def test_old_social_force_json_still_loads_as_the_first_version():
    d = reactive_sfm(5, 0).to_json()
    del d["crowd"]["params"], d["crowd"]["entry"]
    sc = Scenario.from_json(d)
    assert sc.crowd.params is None and sc.crowd.entry is None
    assert type(build_crowd(sc, 0.2)).__name__ == "SocialForceCrowdModel"


def test_bad_crowd_params_name_the_field():
    d = reactive(5, 0).to_json()
    d["crowd"]["params"]["time_horizon"] = -1.0
    with pytest.raises(ValueError, match="crowd.params.time_horizon"):
        Scenario.from_json(d)
    d["crowd"]["params"] = {"teleport": True}
    with pytest.raises(ValueError, match="crowd.params.teleport"):
        Scenario.from_json(d)
    d = reactive_sfm(5, 0).to_json()
    d["crowd"]["params"]["substeps"] = 2.5
    with pytest.raises(ValueError, match="crowd.params.substeps"):
        Scenario.from_json(d)


# -- the social force against pysocialforce's ------------------------------------------------

def _library_and_ours(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    psf = import_pysocialforce()
    sim = psf.Simulator(state.copy())
    lib = psf.forces.SocialForce()
    lib.init(sim, sim.config)
    n = state.shape[0]
    p = SocialForceParams(body_factor=0.0, contact_stiffness=0.0)
    ours = BodySocialForce(sim.peds, np.zeros(n), p, None, np.ones(n, bool))
    return lib.get_force(), ours.get_force()


def test_body_social_force_is_pysocialforces_without_radii_where_its_angle_does_not_wrap():
    rng = np.random.default_rng(1)
    state = np.zeros((6, 6))
    state[:, 0:2] = rng.uniform(-2, 2, (6, 2))
    state[:, 2] = rng.uniform(0.5, 1.3, 6)                    # everyone walks towards +x...
    state[:, 3] = rng.uniform(-0.1, 0.1, 6)
    state[:, 4:6] = state[:, 0:2] + [10.0, 0.0]
    state[:, 0] = np.sort(state[:, 0])[::-1]                  # ...behind nobody (no wrap)
    state[:, 2] *= -1
    lib, ours = _library_and_ours(state)
    np.testing.assert_allclose(ours, lib, atol=1e-9)


def test_pysocialforces_force_vanishes_where_its_angle_wraps_and_ours_does_not():
    # i walks +x at someone 1.5 m ahead (0.1 m to the left) while veering right: the
    # library's theta is ~2 pi and its force on i is zero; ours pushes i back and right
    state = np.array([[0.0, 0.0, 1.0, -0.1, 10.0, 0.0], [1.5, 0.1, 0.0, 0.0, 1.5, 0.1]])
    lib, ours = _library_and_ours(state)
    assert np.allclose(lib[0], 0.0)
    assert ours[0, 0] < -0.5 and ours[0, 1] < -0.5


def test_wall_force_is_pysocialforces_obstacle_force():
    psf = import_pysocialforce()
    from pysocialforce.utils import Config

    sc = reactive_sfm(25, 3)
    model = build_crowd(sc, 0.2, R_PERSON, robot_radius=LIMITS.radius)
    assert isinstance(model, BodySocialForceCrowdModel)
    rng = np.random.default_rng(0)
    s = model.sim.peds.state
    s[:, 0] = rng.uniform(-3, 23, s.shape[0])
    s[:, 1] = rng.uniform(-3.9, 3.9, s.shape[0])
    lib = psf.forces.ObstacleForce()
    lib.init(model.sim, Config({"obstacle_force": {"factor": 10.0, "sigma": 0.2,
                                                   "threshold": 3.0}}))
    ours = next(f for f in model.forces if isinstance(f, WallForce))
    np.testing.assert_allclose(ours.get_force(), lib.get_force(), atol=1e-9)


def test_orca_walls_keep_people_inside():
    sc = reactive(30, 2, time_limit=30.0)
    tr = _stand_still(sc)
    y = tr.people_position[..., 1]
    assert np.nanmax(np.abs(y)) <= 4.0 - R_PERSON + 1e-6
    assert isinstance(build_crowd(sc, 0.2, R_PERSON, robot_radius=0.2), OrcaCrowdModel)
