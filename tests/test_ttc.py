"""The time-to-collision sampler (``comet_opt.planners.ttc``) and its navigation function.

Outcomes are judged from the trajectories (the robot's disc against the people's and the
walls), never from the planner's own flags.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.core.errors import ParamsError
from comet_opt.core.params import CometParams
from comet_opt.core.types import Person, RobotState
from comet_opt.models.profiles import PROFILES, get_profile
from comet_opt.models.unicycle import Unicycle
from comet_opt.planners import Command, Observation, PlannerContext, make_planner
from comet_opt.planners.navigation import navigation_function
from comet_opt.planners.ttc import (
    TTCPlanner,
    TTCSettings,
    calc_horizon,
    calc_time_to_collision,
    predict_people_along,
    sample_targets,
    track_targets,
    ttc_control,
)
from comet_opt.simulation import run_trial
from comet_opt.simulation.crowd import linear_state
from comet_opt.simulation.scenario import LinearCrowd, Scenario, corridor

TB2 = get_profile("turtlebot2")
LIMITS = TB2
NO_WALLS = np.zeros((0, 2, 2))


def _gaps(tr) -> tuple[float, float]:
    """Smallest robot-person and robot-wall gaps (m) of a trajectory, on 10 sub-samples per
    step (everything moves linearly in between)."""
    s = np.linspace(0.0, 1.0, 10, endpoint=False)
    R = tr.position[:-1, None] * (1 - s)[:, None] + tr.position[1:, None] * s[:, None]
    P = (tr.people_position[:-1, None] * (1 - s)[:, None, None]
         + tr.people_position[1:, None] * s[:, None, None])
    d = np.hypot(*(P - R[:, :, None]).transpose(3, 0, 1, 2))
    person = float(np.nanmin(d)) - tr.robot_radius - tr.person_radius if d.size else math.inf
    wall = math.inf
    for (ax, ay), (bx, by) in np.asarray(tr.scenario.walls).reshape(-1, 2, 2):
        u = np.array([bx - ax, by - ay])
        q = R - [ax, ay]
        t = np.clip(q @ u / (u @ u), 0, 1)
        wall = min(wall, float(np.min(np.hypot(*(q - t[..., None] * u).T))) - tr.robot_radius)
    return person, wall


def _scene(positions, velocities, walls=NO_WALLS, start=(0.0, 0.0), goal=(8.0, 0.0),
           heading=0.0, time_limit=40.0) -> Scenario:
    """Individuals walking at constant velocity (not reacting), no wrapping in 1 km."""
    P = np.asarray(positions, float).reshape(-1, 2)
    n = P.shape[0]
    crowd = LinearCrowd(np.arange(1, n + 1), np.arange(n), np.zeros((n, 2)), P,
                        np.asarray(velocities, float).reshape(-1, 2), np.full(n, np.nan),
                        ("none",) * n, (-1e3, 1e3), (-50.0, 50.0), True)
    return Scenario("test", 0, n, list(start), list(goal), heading, walls, time_limit, crowd)


class Straight:
    """Drives at top speed towards the goal, blind: the control that makes the scenes bite."""

    def step(self, obs: Observation) -> Command:
        d = obs.robot.goal - obs.robot.position
        err = math.atan2(d[1], d[0]) - obs.robot.heading
        return Command(0.7, 2.0 * math.atan2(math.sin(err), math.cos(err)))


class Coast:
    """Drives straight on at top speed, blind."""

    def step(self, obs: Observation) -> Command:
        return Command(0.7, 0.0)


def _planner(name: str, robot=TB2, params=None, **options):
    """A fresh built-in planner ``name`` for one trial (the simulator's way)."""
    ctx = PlannerContext(robot, 0.2, params or CometParams(t_h=3.0, constraint="path"),
                         options=options)
    return make_planner(name, ctx)


# -- settings and pure functions ----------------------------------------------------------------

@pytest.mark.parametrize("field, value", [("n_headings", 2), ("speed_fractions", (0.5, 1.5)),
                                          ("speed_fractions", ()), ("reaction_time", -1.0),
                                          ("sim_dt", 0.0), ("ttc_weight", math.nan),
                                          ("horizon", -2.0), ("clearance_margin", 0.0),
                                          ("stop_times", (0.0,)), ("stop_times", "1,x"),
                                          ("stop_fractions", (1.5,))])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ParamsError, match=f"ttc.{field}"):
        TTCSettings(**{field: value})


def test_horizon_covers_braking_plus_reaction_for_every_profile():
    s = TTCSettings()
    assert calc_horizon(TB2.max_v, TB2.max_accel, s) >= 3.5      # 2.33 s to brake + 1.5 s
    for p in PROFILES.values():
        T = calc_horizon(p.max_v, p.max_accel, s)
        assert T >= p.max_v / p.max_accel + s.reaction_time - 1e-12
        assert T >= s.min_horizon
    assert calc_horizon(0.7, 0.3, TTCSettings(horizon=2.0)) == 2.0


def test_targets_cover_the_circle_and_respect_the_speed_cap():
    psi, u = sample_targets(0.3, 1.0, 0.7, 0.0, TTCSettings(), speed_cap=0.35)
    assert u.max() == pytest.approx(0.35) and u.min() == 0.0
    ang = np.sort(np.mod(psi - 1.0, 2 * math.pi))
    assert np.max(np.diff(ang)) <= 2 * math.pi / 72 + 1e-9        # 5 deg apart at most
    assert np.any(np.isclose(psi, 1.0)) and np.any(np.isclose(psi, 0.3))
    back_psi, back_u = sample_targets(0.3, 1.0, 0.7, 0.1, TTCSettings())
    assert np.sum(back_u < 0) == 3 and back_u.min() == pytest.approx(-0.1)


def test_rollouts_respect_the_limits_and_match_the_simulator_model():
    rng = np.random.default_rng(3)
    S, K, h = 40, 20, 0.2
    psi = rng.uniform(-math.pi, math.pi, S)
    u = rng.uniform(-0.1, 0.7, S)
    X, Y, TH, V, W = track_targets(0.5, -1.0, 0.4, 0.5, -1.0, psi, u, np.full(K, h),
                                   TB2.max_v, 0.1, TB2.max_omega, TB2.max_accel,
                                   TB2.max_alpha, 0.3)
    assert np.all(V <= TB2.max_v + 1e-12) and np.all(V >= -0.1 - 1e-12)
    assert np.all(np.abs(W) <= TB2.max_omega + 1e-12)
    assert np.all(np.abs(np.diff(V, axis=1)) <= TB2.max_accel * h + 1e-12)
    assert np.all(np.abs(np.diff(W, axis=1)) <= TB2.max_alpha * h + 1e-12)
    # the simulator's unicycle (exact integration) driven with the rollout's accelerations
    model = Unicycle(h, "exact")
    for s in range(0, S, 7):
        x = np.array([0.5, -1.0, 0.4, 0.5, -1.0])
        for k in range(K):
            x = model.step(x, [(V[s, k + 1] - V[s, k]) / h, (W[s, k + 1] - W[s, k]) / h])
            assert x[0] == pytest.approx(X[s, k + 1], abs=2e-4)
            assert x[1] == pytest.approx(Y[s, k + 1], abs=2e-4)
            assert x[2] == pytest.approx(TH[s, k + 1], abs=1e-9)
    # and every rollout turns onto its target heading
    err = np.abs(np.angle(np.exp(1j * (TH[:, -1] - psi))))
    assert np.all(err[np.abs(u) > 0.05] < 0.05)


def test_time_to_collision_interpolates_the_first_crossing():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    g = np.array([[1.0, 0.5, -0.5, -1.0], [1.0, 1.0, 1.0, 1.0], [-0.1, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(calc_time_to_collision(g, t), [1.5, np.inf, 0.0])


def test_prediction_keeps_people_and_groups_off_the_walls():
    # the corridor's walkers (groups keep formation and turn when their first member meets a
    # wall): over the horizon the wall-aware prediction is the crowd's own future, the straight
    # one runs through the walls
    sc = corridor(50, 7)
    crowd = sc.crowd
    t = np.arange(0.0, 10.01, 0.2)
    P0, V0 = linear_state(crowd, 0.0)
    truth = np.stack([linear_state(crowd, tk)[0] for tk in t])              # (K+1, N, 2)
    label = {i: g for g, grp in enumerate(crowd.known_groups()) for i in grp.ids}
    group_of = np.array([label.get(int(i), -1) for i in crowd.ids])
    pred = predict_people_along(P0, V0, t, sc.walls, 0.3, group_of)
    straight = predict_people_along(P0, V0, t)
    x0, x1 = crowd.x_range
    stays = (P0[:, 0] + V0[:, 0] * t[-1] > x0) & (P0[:, 0] + V0[:, 0] * t[-1] < x1)  # no wrap
    assert stays.sum() > 20
    np.testing.assert_allclose(pred[:, stays], truth[:, stays], atol=1e-6)
    half = sc.walls[1, 0, 1]
    assert np.all(np.abs(pred[..., 1]) <= half - 0.3 + 1e-9)
    assert np.any(np.abs(straight[..., 1]) > half)          # the scene has people bouncing
    alone = predict_people_along(P0, V0, t, sc.walls, 0.3)  # and groups turning together
    assert np.any(np.abs(alone[:, stays] - truth[:, stays]) > 0.1)
    # nobody moves faster than they walk; without walls it is the straight line
    step = np.hypot(*np.diff(pred, axis=0).T)                               # (N, K)
    assert np.all(step <= 0.2 * np.hypot(*V0.T)[:, None] + 1e-9)
    np.testing.assert_array_equal(predict_people_along(P0, V0, t, np.zeros((0, 2, 2))),
                                  straight)


def test_at_fault_term_turns_the_robot_away_from_a_line_it_cannot_pass():
    # a line of walkers across a 3 m corridor, 4 m ahead: every way forward drives into it;
    # with the at-fault term the robot turns away instead (contact, if any, as a walk-in)
    walls = np.array([[[-20.0, -1.5], [30.0, -1.5]], [[-20.0, 1.5], [30.0, 1.5]]])
    P = np.array([[4.0, -1.0], [4.0, 0.0], [4.0, 1.0]])
    V = np.tile([-1.0, 0.0], (3, 1))
    goal = np.array([18.0, 0.0])
    got = {}
    for fw in (0.0, 3.0):
        _, _, info = ttc_control(0.0, 0.0, 0.0, 0.5, 0.0, TB2, P, V, np.full(3, 0.3), walls,
                                 goal, 0.2, TTCSettings(fault_weight=fw))
        got[fw] = info
    assert math.isfinite(got[0.0]["ttc"]) and got[0.0]["target"][1] == pytest.approx(0.7)
    assert got[3.0]["ttc"] == math.inf
    assert math.cos(got[3.0]["target"][0]) < 0.0                  # heading back, away from it


def test_slow_down_gives_way_when_every_slow_target_is_caught():
    # under a deviation layer's speed cap (CoMet's "infeasible": slow down) a faster walker
    # closes from behind in a narrow corridor: the hard cap is caught, the soft one speeds up;
    # alone, both keep to the cap
    walls = np.array([[[-20.0, -0.75], [30.0, -0.75]], [[-20.0, 0.75], [30.0, 0.75]]])
    goal = np.array([18.0, 0.0])
    none = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    behind = (np.array([[-1.6, 0.0]]), np.array([[0.9, 0.0]]), np.array([0.3]))
    for soft in (False, True):
        s = TTCSettings(cap_evasion=soft)
        _, _, alone = ttc_control(0.0, 0.0, 0.0, 0.35, 0.0, TB2, *none, walls, goal, 0.2, s,
                                  speed_cap=0.35)
        assert alone["target"][1] <= 0.35 + 1e-12
        v, _, caught = ttc_control(0.0, 0.0, 0.0, 0.35, 0.0, TB2, *behind, walls, goal, 0.2,
                                   s, speed_cap=0.35)
        if soft:
            assert caught["ttc"] == math.inf and v > 0.35
        else:
            assert math.isfinite(caught["ttc"]) and v <= 0.35 + 1e-12


def test_the_previous_target_is_tried_again():
    sc = _scene([[6.0, 0.8]], [[-0.5, 0.0]])
    planner = _planner("ttc")
    seen = []

    def record(k, obs, cmd, pl):
        seen.append(dict(pl.last_info))

    run_trial(sc, planner, LIMITS, record=record)
    first, later = seen[0]["candidates"], seen[1]["candidates"]
    assert later == first + 1
    alone = _planner("ttc", ttc=TTCSettings(keep_target=False))
    seen.clear()
    run_trial(sc, alone, LIMITS, record=record)
    assert seen[1]["candidates"] == seen[0]["candidates"]


def test_commands_stay_within_one_period_of_the_limits():
    rng = np.random.default_rng(11)
    walls = np.array([[[-20.0, -4.0], [30.0, -4.0]], [[-20.0, 4.0], [30.0, 4.0]]])
    for _ in range(30):
        v, w = float(rng.uniform(0, 0.7)), float(rng.uniform(-3.0, 3.0))
        n = int(rng.integers(0, 25))
        P = rng.uniform([-3, -3.5], [7, 3.5], (n, 2))
        Vp = rng.normal(0, 0.8, (n, 2))
        cap = None if rng.random() < 0.5 else float(rng.uniform(0.1, 0.7))
        vc, wc, info = ttc_control(0.0, float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)),
                                   v, w, TB2, P, Vp, np.full(n, 0.3), walls,
                                   np.array([18.0, 0.0]), 0.2, TTCSettings(), speed_cap=cap)
        assert 0.0 <= vc <= TB2.max_v + 1e-12 and abs(wc) <= TB2.max_omega + 1e-12
        assert abs(vc - v) <= TB2.max_accel * 0.2 + 1e-9
        assert abs(wc - w) <= TB2.max_alpha * 0.2 + 1e-9
        if cap is not None and info["ttc"] == math.inf:   # evading may exceed the cap
            assert vc <= max(cap, v - TB2.max_accel * 0.2) + 1e-9
        assert info["horizon"] >= 3.8 and info["mode"] in ("free", "evade", "wall")


def test_relaxed_people_are_passed_between_others_are_not():
    # two people standing 1.4 m apart straight ahead: the body fits between them, the social
    # margin does not, unless CoMet relaxes them (its fallback group)
    P = np.array([[1.6, 0.7], [1.6, -0.7]])
    args = (0.0, 0.0, 0.0, 0.5, 0.0, TB2, P, np.zeros((2, 2)), np.full(2, 0.3), NO_WALLS,
            np.array([6.0, 0.0]), 0.2, TTCSettings())
    _, _, strict = ttc_control(*args)
    _, _, relaxed = ttc_control(*args, relaxed=np.array([True, True]))
    assert abs(relaxed["target"][0]) < math.radians(3) and math.isinf(relaxed["ttc"])
    assert abs(strict["target"][0]) > math.radians(10)          # it goes round instead


def test_navigation_function_leads_round_a_standing_group():
    walls = np.array([[[-3.0, -4.0], [23.0, -4.0]], [[-3.0, 4.0], [23.0, 4.0]]])
    C = np.array([[4.0, -0.35], [4.0, 0.45], [4.4, 0.05]])
    nf = navigation_function([19.0, 0.0], [1.0, 0.0], C, np.full(3, 0.73), walls, 0.2)
    # in free space it is the distance (16-connected grid: within 2.7 %)
    far = nf(np.array([10.0, 12.0]), np.array([1.0, -2.0]))
    euclid = np.hypot(19.0 - np.array([10.0, 12.0]), np.array([1.0, -2.0]))
    assert np.all(far >= euclid - 1e-9) and np.all(far <= 1.03 * euclid)
    # in front of the group, a step aside is progress; a step straight on is not
    front = float(nf(np.array([2.8]), np.array([0.0]))[0])
    aside = float(nf(np.array([2.8]), np.array([0.4]))[0])
    ahead = float(nf(np.array([3.1]), np.array([0.0]))[0])
    assert aside < front and ahead > aside
    assert front > 16.2 + 0.3                       # the way round, not the straight line


def test_navigation_grid_blocks_the_cells_the_whole_grid_test_blocks(monkeypatch):
    """Each disc is tested on its bounding box only: the blocked cells are those of the same
    test over the whole grid, bit for bit (discs on cell centres and edges, tiny and wide
    ones, far from the origin, at the grid's border)."""
    from comet_opt.planners import navigation as nav

    seen = {}
    real = nav.grid_distances

    def capture(blocked, source, resolution):
        seen["blocked"] = blocked.copy()
        return real(blocked, source, resolution)

    monkeypatch.setattr(nav, "grid_distances", capture)
    rng = np.random.default_rng(5)
    for trial in range(150):
        off = rng.choice([0.0, 1e3, 1e5]) * rng.uniform(-1, 1, 2)
        k = int(rng.integers(1, 40))
        C = rng.uniform(-10, 10, (k, 2)) + off
        if trial % 5 == 0:
            C = np.round(C / 0.05) * 0.05
        R = rng.choice([0.02, float(rng.uniform(0.3, 1.2)), float(rng.uniform(2, 6))], k)
        goal, robot = rng.uniform(-30, 30, 2) + off, rng.uniform(-5, 5, 2) + off
        res = float(rng.choice([0.05, 0.1, 0.25]))
        nav.navigation_function(goal, robot, C, R, np.zeros((0, 2, 2)), 0.3, res)
        lo = np.vstack([goal, robot, C]).min(axis=0) - 3.0
        hi = np.vstack([goal, robot, C]).max(axis=0) + 3.0
        gx = lo[0] + res * np.arange(int(math.ceil((hi[0] - lo[0]) / res)) + 1)
        gy = lo[1] + res * np.arange(int(math.ceil((hi[1] - lo[1]) / res)) + 1)
        GX, GY = np.meshgrid(gx, gy, indexing="ij")
        whole = np.zeros(GX.shape, bool)
        for (cx, cy), r in zip(C, R, strict=True):
            whole |= (GX - cx) ** 2 + (GY - cy) ** 2 < r * r
        whole[int(round((goal[0] - lo[0]) / res)), int(round((goal[1] - lo[1]) / res))] = False
        np.testing.assert_array_equal(seen["blocked"], whole)


# -- closed loop, judged from the trajectory -------------------------------------------------

@pytest.mark.parametrize("speed, dy", [(1.3, 0.0), (1.0, 0.1), (0.6, -0.1)])
def test_head_on_walker_avoided_without_contact_by_every_comet_planner(speed, dy):
    sc = _scene([[7.0, dy]], [[-speed, 0.0]])
    blind, _ = _gaps(run_trial(sc, Straight(), LIMITS))
    assert blind < 0.0                                 # the scene bites: straight on hits
    for name in ("ttc", "ttc-comet", "ttc-frozone", "dwa-comet", "mpc-comet"):
        tr = run_trial(sc, _planner(name), LIMITS)
        person, _ = _gaps(tr)
        assert person > 0.0, name
        assert tr.reached and tr.t[-1] < 25.0


def test_braking_copies_let_the_walkers_pass_where_the_plain_fan_is_hit():
    # a 4 m corridor, six walkers in both directions (found by a search of random scenes):
    # every target driven for the whole horizon meets someone, and the plain fan is hit;
    # stepping aside and stopping (the fan's braking copies, ``stop_times``) is not
    walls = np.array([[[-20.0, -2.0], [30.0, -2.0]], [[-20.0, 2.0], [30.0, 2.0]]])
    P = [[3.87, -1.43], [3.57, -0.13], [-2.02, 1.4], [-3.62, 0.13], [9.65, 1.58],
         [-3.57, 0.69]]
    V = [[-1.17, 0.0], [-1.17, 0.0], [1.26, 0.0], [1.28, 0.0], [-0.83, 0.0], [1.1, 0.0]]
    sc = _scene(P, V, walls, goal=(8.0, 0.0), time_limit=30.0)
    plain, _ = _gaps(run_trial(sc, _planner("ttc", ttc=TTCSettings(stop_times=())), LIMITS))
    assert plain < 0.0
    tr = run_trial(sc, _planner("ttc"), LIMITS)
    person, wall = _gaps(tr)
    assert person > 0.0 and wall >= 0.0 and tr.reached


def test_a_braking_target_is_kept_braking_at_the_same_time():
    # the fan only stops, so the previous step's target (full speed ahead) is taken: chosen
    # braking 1 s after the previous step, it brakes 0.8 s from now; one that did not brake
    # still does not
    s = TTCSettings(stop_times=(), n_headings=4, speed_fractions=(0.0,), reverse=False)
    args = (0.0, 0.0, 0.0, 0.7, 0.0, TB2, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0),
            NO_WALLS, np.array([8.0, 0.0]), 0.2, s)
    _, _, info = ttc_control(*args, previous=(0.0, 0.7, 1.0))
    assert info["target"] == (0.0, 0.7) and info["brake"] == pytest.approx(0.8)
    _, _, info = ttc_control(*args, previous=(0.0, 0.7, None))
    assert info["target"] == (0.0, 0.7) and info["brake"] is None
    _, _, info = ttc_control(*args[:-1], TTCSettings(n_headings=4, reverse=False))
    assert info["brake"] is None                   # open road: nothing brakes


def test_walls_are_never_touched_in_a_narrow_passage():
    # a 1.3 m wide corridor, a person standing by one wall: the way past is 0.7 m wide, by
    # the other wall; the robot starts heading into that wall
    walls = np.array([[[-2.0, -0.65], [12.0, -0.65]], [[-2.0, 0.65], [12.0, 0.65]]])
    sc = _scene([[4.0, -0.35]], [[0.0, 0.0]], walls, start=(0.0, -0.2), goal=(8.0, 0.0),
                heading=0.6)
    _, blind_wall = _gaps(run_trial(sc, Coast(), LIMITS))
    assert blind_wall < 0.0
    for name in ("ttc", "ttc-comet"):
        tr = run_trial(sc, _planner(name), LIMITS)
        person, wall = _gaps(tr)
        assert wall >= 0.0 and person >= 0.0
        assert wall < 0.2                               # it did pass close to the wall
        assert tr.reached


def test_planner_step_returns_a_command_and_keeps_its_navigation_cache():
    pl = _planner("ttc")
    assert isinstance(pl, TTCPlanner)
    people = (Person(1, [3.0, 0.0], [0.0, 0.0]), Person(2, [5.0, 1.0], [-1.0, 0.0]))
    robot = RobotState([0.0, 0.0], 0.0, [0.3, 0.0], [8.0, 0.0])
    obs = Observation.of(0.0, robot, 0.0, people, walls=NO_WALLS, dt=0.2)
    cmd = pl.step(obs)
    assert isinstance(cmd, Command) and cmd.mode in ("free", "evade")
    pl.step(obs)
    assert pl.navigation.computed == 1                  # the standing person did not move
