"""Planners: DWA's pure functions, the deviation planners, the registry, sweeps and the CLI."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from comet_opt.cli import main
from comet_opt.core.problem import DeviationProblem
from comet_opt.core.types import Person, RobotState
from comet_opt.evaluation.report import write_csv
from comet_opt.evaluation.trials import CSV_COLUMNS, EvalConfig, run_sweep, sweep_specs
from comet_opt.method.scene import cone_zones
from comet_opt.models.profiles import get_profile
from comet_opt.models.unicycle import Unicycle
from comet_opt.planners import (
    Command,
    Observation,
    PlannerContext,
    available_planners,
    make_planner,
    register_planner,
)
from comet_opt.planners.dwa import (
    DWAConfig,
    calc_admissible,
    calc_dynamic_window,
    calc_free_distance,
    calc_wall_gaps,
    dwa_control,
    predict_trajectories,
    window_admissible,
)
from comet_opt.solvers import solve_deviation

LIMITS = get_profile("turtlebot2")


def _obs(people=(), v=0.5):
    robot = RobotState([0, 0], 0.0, [v, 0], [10, 0])
    return Observation.of(0.0, robot, 0.0, tuple(people), (), np.zeros((0, 2, 2)), 0.2)


def test_dynamic_window_respects_speed_and_acceleration_limits():
    lo, hi, wlo, whi = calc_dynamic_window(0.69, 3.0, LIMITS, 0.2)
    assert hi == LIMITS.max_v and lo == pytest.approx(0.69 - 0.3 * 0.2)
    assert whi == LIMITS.max_omega and wlo == pytest.approx(3.0 - 3.5 * 0.2)
    lo, _, _, _ = calc_dynamic_window(0.01, 0.0, LIMITS, 0.2)
    assert lo == 0.0                                      # no reversing


def test_rollouts_are_exact_unicycle_arcs():
    V, W = np.array([0.5, 0.4, 0.3]), np.array([0.0, 1.0, -2.0])
    times = np.array([0.5, 1.0, 2.0])
    X, Y, TH = predict_trajectories(1.0, 2.0, 0.3, V, W, times)
    model = Unicycle(0.01, "exact")
    for s in range(3):
        x = np.array([1.0, 2.0, 0.3, V[s], W[s]])
        for k in range(200):
            x = model.step(x, [0.0, 0.0])
            if k + 1 in (50, 100, 200):
                j = {50: 0, 100: 1, 200: 2}[k + 1]
                assert X[s, j] == pytest.approx(x[0], abs=1e-9)
                assert Y[s, j] == pytest.approx(x[1], abs=1e-9)
                assert TH[s, j] == pytest.approx(x[2], abs=1e-9)


def test_wall_gap_is_distance_to_the_segment_minus_the_radius():
    walls = np.array([[[0.0, 1.0], [4.0, 1.0]]])
    X = np.array([[0.0, 2.0, 6.0]])
    Y = np.array([[0.0, 0.5, 1.0]])
    g = calc_wall_gaps(X, Y, walls, 0.2)
    np.testing.assert_allclose(g, [[0.8, 0.3, 1.8]])


def test_dwa_steers_around_a_person_ahead_and_relaxed_ids_drop_the_margin():
    p = Person(1, [1.4, 0.0], [0.0, 0.0])
    cmd, info = dwa_control(_obs([p]), LIMITS, DWAConfig(), 0.3)
    # 0.9 m of free way is enough to brake from 0.56 m/s: all admissible, not all conflict-free
    assert cmd.admissible and info["admissible"] == info["candidates"]
    assert info["conflict_free"] < info["candidates"]
    assert abs(cmd.omega) > 0.1                               # turns away rather than straight
    # two people standing with a 1.3 m gap straight ahead: contact fits, the 0.25 m social
    # margin does not, unless they are relaxed (CoMet's fallback group)
    a, b = Person(1, [1.6, 0.65], [0, 0]), Person(2, [1.6, -0.65], [0, 0])
    cfg = DWAConfig(clearance_cost_gain=0.0)
    _, strict = dwa_control(_obs([a, b]), LIMITS, cfg, 0.3)
    _, relaxed = dwa_control(_obs([a, b]), LIMITS, cfg, 0.3, relaxed_ids=frozenset({1, 2}))
    assert relaxed["conflict_free"] > strict["conflict_free"]


def test_dwa_horizon_covers_braking_plus_reaction_and_sees_a_walker_coming():
    cfg = DWAConfig()
    assert cfg.horizon(LIMITS) == pytest.approx(0.7 / 0.3 + cfg.reaction_time)   # 3.83 s
    for profile in ("turtlebot3_burger", "turtlebot4"):
        lim = get_profile(profile)
        assert cfg.horizon(lim) >= max(cfg.min_predict_time, lim.max_v / lim.max_accel)
    assert cfg.rollout_times(LIMITS)[-1] >= cfg.horizon(LIMITS) - 1e-9
    # a walker 4.5 m ahead closing at 1.2 + 0.5 m/s meets the robot after ~2.4 s: beyond the
    # former 2 s rollout, inside this one, so straight on is no longer conflict-free
    walker = Person(1, [4.5, 0.0], [-1.2, 0.0])
    _, info = dwa_control(_obs([walker]), LIMITS, cfg, 0.3)
    _, short = dwa_control(_obs([walker]), LIMITS, DWAConfig(predict_time=2.0), 0.3)
    assert short["conflict_free"] == short["candidates"]
    assert info["conflict_free"] < info["candidates"]


def test_admissible_means_the_robot_can_brake_before_contact():
    # Fox et al. 1997: v dt + v^2 / (2 a) <= dist(v, w); TurtleBot 2: a = 0.3 m/s^2, dt 0.2 s
    V = np.array([0.0, 0.3, 0.5, 0.7])
    need = V * 0.2 + V ** 2 / 0.6                          # 0, 0.21, 0.517, 0.957 m
    ok = calc_admissible(V, np.full(4, 0.6), LIMITS, 0.2)
    assert ok.tolist() == [True, True, True, False] and need[2] <= 0.6 < need[3]
    # a body 1.2 m ahead (gap 0.72 m): braking distances decide, the person's motion does not
    walker = Person(1, [1.2, 0.0], [-1.0, 0.0])
    times = DWAConfig(predict_time=2.0).times
    X, Y, _ = predict_trajectories(0.0, 0.0, 0.0, V, np.zeros(4), times)
    gaps = np.hypot(X - 1.2, Y) - (LIMITS.radius + 0.3)
    free = calc_free_distance(V, times, gaps)
    # 0.3 m/s drives 0.6 m in the 2 s rollout and never touches; faster ones stop at the last
    # sample before contact (0.7 m of the 0.723 m)
    assert free[0] == free[1] == np.inf
    np.testing.assert_allclose(free[2:], [0.7, 0.7])
    # so standing still in front of a walker is admissible, but it is not conflict-free
    cmd, info = dwa_control(_obs([walker], v=0.0), LIMITS, DWAConfig(predict_time=2.0), 0.3)
    assert cmd.admissible and info["admissible"] == info["candidates"]
    assert info["conflict_free"] < info["candidates"]
    assert window_admissible(_obs([walker], v=0.0), LIMITS)


def test_dwa_reports_a_freeze_when_nothing_is_admissible():
    # people closing in from every side
    ring = [Person(i, [0.8 * math.cos(a), 0.8 * math.sin(a)],
                   [-0.8 * math.cos(a), -0.8 * math.sin(a)])
            for i, a in enumerate(np.linspace(0, 2 * math.pi, 12, endpoint=False))]
    cmd, info = dwa_control(_obs(ring), LIMITS, DWAConfig(), 0.3)
    assert not cmd.admissible and info["admissible"] == 0


def test_cone_zones_block_exactly_the_deviations_beyond_the_limit():
    robot = RobotState([1, 2], 0.4, [0.7 * math.cos(0.4), 0.7 * math.sin(0.4)], [9, 9])
    zones = cone_zones(robot, 2.1, math.radians(60))
    from comet_opt.solvers.exact import blocked_mask

    prob = DeviationProblem(robot.position, robot.velocity, robot.goal, 3.0, zones)
    phis = np.radians([0.0, 59.0, 60.0, -60.0, 61.0, -61.0, 120.0, 180.0])
    blocked = blocked_mask(prob, phis).any(axis=0)
    assert blocked.tolist() == [False, False, False, False, True, True, True, True]
    # a goal behind the robot: the best admissible deviation is the cone's edge
    prob = DeviationProblem(robot.position, robot.velocity, [-9, 2], 3.0, zones)
    res = solve_deviation(prob)
    assert res.mode == "free"      # phi = 0 is free; the goal direction is not a zone


def test_register_planner_runs_a_user_planner_through_the_evaluation():
    class Straight:
        def step(self, obs):
            return Command(0.5, 0.0)

    register_planner("test-straight", lambda ctx: Straight(), replace=True)
    assert "test-straight" in available_planners()
    with pytest.raises(ValueError, match="already registered"):
        register_planner("dwa", lambda ctx: Straight())
    with pytest.raises(ValueError, match="factory"):
        register_planner("x", 3)
    with pytest.raises(KeyError, match="available"):
        make_planner("no-such-planner", PlannerContext(LIMITS, 0.2))
    rows, timing = run_sweep(sweep_specs("corridor", [0], ["test-straight"], 1), EvalConfig())
    assert rows[0]["planner"] == "test-straight" and rows[0]["success"]
    assert rows[0]["avg_deviation_deg"] == 0.0
    assert timing["trials"] == 1


def _csv_text(rows, path):
    write_csv(rows, path)
    return path.read_text()


def test_same_seed_same_csv_serial_parallel_and_dask(tmp_path):
    specs = sweep_specs("corridor", [10], ["dwa", "dwa-comet"], 2, seed=5)
    cfg = EvalConfig()
    a, _ = run_sweep(specs, cfg)
    b, _ = run_sweep(list(reversed(specs)), cfg, jobs=2)
    c, t = run_sweep(specs, cfg, jobs=1, executor="dask", dask_processes=False)
    assert t["executor"] == "dask"
    ta = _csv_text(a, tmp_path / "a.csv")
    assert ta == _csv_text(b, tmp_path / "b.csv") == _csv_text(c, tmp_path / "c.csv")
    header = next(csv.reader(ta.splitlines()))
    assert tuple(header[:len(CSV_COLUMNS)]) == CSV_COLUMNS
    assert {"scenario", "peds", "planner", "seed", "success", "collision", "frozen",
            "freeze_events", "avg_deviation_deg", "path_length_norm", "time_to_goal",
            "min_distance"} <= set(header)


def test_simulate_command_writes_csv_and_report(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--peds", "5", "10", "--trials", "1", "--planners", "dwa",
               "dwa-comet", "--out", str(out), "--jobs", "1", "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "report:" in printed and str(out / "report.md") in printed
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == 4 and {r["planner"] for r in rows} == {"dwa", "dwa-comet"}
    report = (out / "report.md").read_text()
    assert "Avg. deviation angle" in report and "(*41.07*)" in report
    assert (out / "metrics.png").stat().st_size > 0
    assert (out / "trajectories.png").stat().st_size > 0
    assert (out / "figure_scenario.json").exists()


def test_simulate_command_rejects_bad_input_with_status_2(tmp_path, capsys):
    assert main(["simulate", "--planners", "nope", "--out", str(tmp_path)]) == 2
    assert "--planners" in capsys.readouterr().err
    assert main(["simulate", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "--robot", "r2d2", "--out", str(tmp_path)]) == 2
    assert not (tmp_path / "trials.csv").exists()


@pytest.mark.parametrize("dt", [0.05, 0.1, 0.2])
def test_window_spans_window_time_but_each_command_stays_within_one_period(dt):
    # The candidates are the speeds reachable within window_time, whatever the control
    # rate; the command returned is the first step towards the chosen one (one period's limits).
    assert DWAConfig().window_span(dt) == dt          # default: one control period
    config = DWAConfig(window_time=0.2)
    lo_v, hi_v, lo_w, hi_w = calc_dynamic_window(0.0, 0.0, LIMITS, config.window_span(dt))
    assert hi_w == pytest.approx(LIMITS.max_alpha * 0.2) and lo_w == pytest.approx(-hi_w)
    assert hi_v == pytest.approx(LIMITS.max_accel * 0.2)
    assert config.window_span(0.5) == 0.5            # never narrower than one period
    person = Person(1, [1.2, 0.05], [0.0, 0.0])    # just left of the path: turn right
    for v, w in [(0.0, 0.0), (0.4, 0.5), (0.7, -1.0)]:
        robot = RobotState([0, 0], 0.0, [v, 0], [10, 0])
        obs = Observation.of(0.0, robot, w, (person,), (), np.zeros((0, 2, 2)), dt)
        cmd, _ = dwa_control(obs, LIMITS, config)
        assert abs(cmd.v - v) <= LIMITS.max_accel * dt + 1e-12
        assert abs(cmd.omega - w) <= LIMITS.max_alpha * dt + 1e-12
        assert 0.0 <= cmd.v <= LIMITS.max_v
    with pytest.raises(ValueError, match="window_time"):
        DWAConfig(window_time=0.0)
