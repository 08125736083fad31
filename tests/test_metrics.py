"""SPEC §7 metrics on hand-made trajectories with known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.evaluation.metrics import (
    average_deviation_deg,
    contact_episodes,
    freeze_events,
    freeze_mask,
    group_intrusions,
    halted_mask,
    min_gap,
    no_admissible_mask,
    normalized_path_length,
    path_length,
    smoothness,
    success,
    time_to_goal,
    trial_metrics,
)
from comet_opt.models.profiles import get_profile
from comet_opt.simulation.scenario import corridor
from comet_opt.simulation.simulator import Trajectory

TB2 = get_profile("turtlebot2")
DT = 0.2


def _straight(T, v, x0=0.0, y=0.0):
    """A robot driving along +x at constant speed ``v`` (m/s): positions, headings, speeds."""
    x = x0 + v * DT * np.arange(T)
    return np.stack([x, np.full(T, y)], axis=1), np.zeros(T), np.full(T, float(v))


def test_average_deviation_is_the_mean_absolute_heading_error_in_degrees():
    # start-goal line points along +y; headings 90, 0 and 180 deg -> errors 0, 90, 90
    h = np.radians([90.0, 0.0, 180.0])
    assert average_deviation_deg(h, [0, 0], [0, 5]) == pytest.approx(60.0)
    # wrapping: heading -170 deg against a line at 170 deg is 20 deg off
    assert average_deviation_deg(np.radians([-170.0]), [0, 0], [-1, math.tan(
        math.radians(10))]) == pytest.approx(20.0)


def test_path_length_of_a_detour():
    P = np.array([[0, 0], [3, 4], [6, 0]], float)
    assert path_length(P) == pytest.approx(10.0)
    assert normalized_path_length(P, [0, 0], [6, 0]) == pytest.approx(10 / 6)
    assert normalized_path_length(np.array([[0, 0], [2, 0]]), [0, 0], [2, 0]) == 1.0


def test_freezing_is_a_halt_of_one_second_away_from_the_goal():
    dt = 0.2
    speed = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5, 0.0])
    at_goal = np.zeros(12, bool)
    at_goal[-1] = True                       # stopped at the goal: not frozen
    f = freeze_mask(speed, at_goal, dt, static_speed=0.1, min_duration=1.0)
    # steps 2-6: 5 x 0.2 s = 1 s stopped; 8-9: 0.4 s (not a freeze)
    assert f.tolist() == [False, False, True, True, True, True, True, False, False, False,
                          False, False]
    # 0.8 s is not enough; reversing slowly at -0.3 m/s is moving
    assert not halted_mask(np.r_[0.5, np.zeros(4), 0.5], np.zeros(6, bool), dt).any()
    assert not halted_mask(np.full(8, -0.3), np.zeros(8, bool), dt).any()
    assert freeze_events(f) == 1
    assert freeze_events(np.array([True, False, True])) == 2
    assert freeze_events(np.zeros(0, bool)) == 0


def test_time_to_goal_and_success():
    t = np.arange(5) * 0.5
    P = np.array([[0, 0], [1, 0], [1.8, 0], [1.95, 0], [2, 0]], float)
    assert time_to_goal(t, P, [2, 0], tolerance=0.3) == 1.0
    assert success(t, P, [2, 0], time_limit=2.0)
    assert not success(t, P, [2, 0], time_limit=0.5)
    assert math.isnan(time_to_goal(t, P, [9, 0]))


def test_min_gap_sees_a_crossing_between_samples():
    # robot static at the origin; a person crosses from (-1, 0.5) to (1, 0.5) in one step:
    # at the samples the distance is 1.118, in between it is 0.5
    R = np.zeros((2, 2))
    P = np.array([[[-1.0, 0.5]], [[1.0, 0.5]]])
    assert min_gap(R, P, contact=0.4, max_jump=3.0) == pytest.approx(0.1)
    # a jump beyond max_jump counts as a teleport (wrap-around): samples only
    P2 = np.array([[[-1.25, 0.5]], [[1.25, 0.5]]])
    assert min_gap(R, P2, contact=0.4, max_jump=1.0) == pytest.approx(math.hypot(1.25, .5) - .4)
    # absent people (NaN) are ignored; nobody at all gives inf
    P3 = np.array([[[np.nan, np.nan]], [[3.0, 0.0]]])
    assert min_gap(R, P3, contact=0.5) == pytest.approx(2.5)
    assert min_gap(R, np.zeros((2, 0, 2)), 0.5) == math.inf
    # overlap is a negative gap (a collision)
    assert min_gap(np.zeros((1, 2)), np.array([[[0.3, 0.0]]]), 0.5) == pytest.approx(-0.2)


def test_group_intrusions_count_entries_by_level():
    # two-person group standing at (5, -0.6) and (5, 0.6): the robot drives through along y=0
    T = 11
    robot = np.stack([np.linspace(0, 10, T), np.zeros(T)], axis=1)
    people = np.tile(np.array([[5.0, -0.6], [5.0, 0.6], [5.0, 3.0], [5.0, 5.0]]), (T, 1, 1))
    groups = [((1, 2), "low"), ((3, 4), "high")]
    out = group_intrusions(robot, people, np.array([1, 2, 3, 4]), groups, robot_radius=0.2)
    assert out == {"low": 1, "medium": 0, "high": 0}
    # passing beside the group at y = 1.0 (0.4 m from its hull) is no intrusion
    beside = robot + [0.0, 1.0]
    out = group_intrusions(beside, people, np.array([1, 2, 3, 4]), groups, robot_radius=0.2)
    assert out["low"] == 0


def test_smoothness_of_a_constant_acceleration_ramp():
    dt = 0.1
    v = 0.1 * np.arange(6)                   # a = 1 m/s^2 exactly, no jerk
    w = np.array([0, 0, 0.5, 0.5, 0.5, 0.5])  # one angular step of 5 rad/s^2
    s = smoothness(v, w, dt)
    assert s["rms_lin_acc"] == pytest.approx(1.0)
    assert s["rms_lin_jerk"] == pytest.approx(0.0, abs=1e-9)
    assert s["rms_ang_acc"] == pytest.approx(math.sqrt(25 / 5))
    assert s["rms_ang_jerk"] == pytest.approx(math.sqrt((50 ** 2 * 2) / 4))


# -- the environment judges: contacts, faults, walls, halts, no-admissible steps ----------------
def test_a_robot_driving_into_a_standing_person_is_at_fault():
    R, h, v = _straight(20, 0.5)                    # 0.1 m per step towards x = 1.5
    P = np.tile([[1.5, 0.0]], (20, 1, 1))
    ep = contact_episodes(R, h, v, P, np.zeros((0, 2, 2)), 0.177, 0.3, DT)
    assert len(ep) == 1 and ep[0].kind == "person" and ep[0].at_fault
    # first instant: centre distance 0.477 reached at x = 1.023 m, i.e. t = 2.046 s
    assert ep[0].time == pytest.approx((1.5 - 0.477) / 0.5, abs=1e-9)
    assert ep[0].approach == pytest.approx(0.5) and ep[0].speed == pytest.approx(0.5)


def test_a_person_walking_into_a_stopped_robot_is_a_walk_in():
    R, h, v = _straight(20, 0.0)
    px = 2.0 - 0.8 * DT * np.arange(20)                 # walking at the robot at 0.8 m/s
    P = np.stack([px, np.zeros(20)], axis=1)[:, None, :]
    ep = contact_episodes(R, h, v, P, np.zeros((0, 2, 2)), 0.177, 0.3, DT)
    assert len(ep) == 1 and not ep[0].at_fault and ep[0].speed == 0.0
    # the robot backing away at 0.1 m/s when the walker arrives: also a walk-in
    R2, h2, v2 = _straight(20, -0.1)
    ep = contact_episodes(R2, h2, v2, P, np.zeros((0, 2, 2)), 0.177, 0.3, DT)
    assert len(ep) == 1 and ep[0].approach < 0 and not ep[0].at_fault


def test_a_wall_scrape_is_a_collision_at_fault():
    # drifting towards a wall at y = 0.5 while driving along x
    T = 30
    x = 0.5 * DT * np.arange(T)
    y = 0.02 * np.arange(T)
    R = np.stack([x, y], axis=1)
    h = np.full(T, math.atan2(0.02, 0.1))
    v = np.full(T, math.hypot(0.1, 0.02) / DT)
    wall = np.array([[[-5.0, 0.5], [20.0, 0.5]]])
    ep = contact_episodes(R, h, v, np.zeros((T, 0, 2)), wall, 0.177, 0.3, DT)
    assert len(ep) == 1 and ep[0].kind == "wall" and ep[0].at_fault
    assert ep[0].time == pytest.approx((0.5 - 0.177) / 0.02 * DT, abs=DT / 4 + 1e-9)
    assert not contact_episodes(R * [1, 0], h * 0, v, np.zeros((T, 0, 2)), wall, 0.177, 0.3, DT)


def test_separate_touches_are_separate_episodes_and_a_wrap_is_no_contact():
    R, h, v = _straight(12, 0.0)
    touch = np.array([[0.4, 0.0]])
    far = np.array([[3.0, 0.0]])
    P = np.stack([far, touch, touch, far, far, touch, far, far, far, far, far, far])
    assert len(contact_episodes(R, h, v, P, np.zeros((0, 2, 2)), 0.177, 0.3, DT)) == 2
    # a person wrapping from x = +10 to x = -10 (a teleport) passes through nobody
    Pw = np.stack([np.array([[10.0, 0.2]])] * 6 + [np.array([[-10.0, 0.2]])] * 6)
    assert not contact_episodes(R, h, v, Pw, np.zeros((0, 2, 2)), 0.177, 0.3, DT)


def test_a_close_pass_at_speed_is_a_no_admissible_step_but_not_a_freeze():
    # the TurtleBot 2 at 0.7 m/s; a pedestrian crosses its path at 1.6 m/s just ahead and
    # passes 0.12 m clear: for two steps no command of the window could brake in time for the
    # body as it stands, but the robot never stops, so this is not a freeze
    T = 40
    t = DT * np.arange(T)
    R, h, v = _straight(T, 0.7)
    w = np.zeros(T)
    P = np.stack([np.full(T, 3.0), 2.0 - 1.6 * (t - 2.1)], axis=1)[:, None, :]
    assert min_gap(R, P, TB2.radius + 0.3) == pytest.approx(0.123, abs=2e-3)
    mask = no_admissible_mask(R, h, v, w, P, np.zeros((0, 2, 2)), TB2, 0.3, DT)
    assert np.flatnonzero(mask).tolist() == [16, 17]
    assert not halted_mask(v, np.zeros(T, bool), DT).any()
    assert not contact_episodes(R, h, v, P, np.zeros((0, 2, 2)), TB2.radius, 0.3, DT)
    # a body standing 0.8 m ahead all along: every step (but the last, which has no command)
    ahead = (R + [0.8, 0.0])[:, None, :]
    assert no_admissible_mask(R, h, v, w, ahead, np.zeros((0, 2, 2)), TB2, 0.3, DT).sum() \
        == T - 1
    assert not no_admissible_mask(R, h, v, w, np.zeros((T, 0, 2)), np.zeros((0, 2, 2)), TB2,
                                  0.3, DT).any()


def _trajectory(R, h, v, P, walls=None, goal=(9.0, 0.0), planner_flag=True):
    T = R.shape[0]
    sc = corridor(0, 0)
    sc = type(sc)(sc.name, 0, P.shape[1], R[0], goal, 0.0,
                  np.zeros((0, 2, 2)) if walls is None else walls, DT * (T - 1), sc.crowd)
    return Trajectory(sc, "hand", DT, TB2.radius, 0.3, 0.3, DT * np.arange(T), R, h, v,
                      np.zeros(T), np.zeros((T - 1, 2)), np.full(T - 1, planner_flag),
                      ["frozen" if not planner_flag else ""] * (T - 1), np.zeros(T - 1),
                      np.arange(1, P.shape[1] + 1), P, np.zeros_like(P), robot=TB2)


def test_trial_metrics_report_every_outcome_from_the_trajectory():
    # a 1 s halt in the middle, then a drive into a standing person
    v = np.r_[np.full(10, 0.5), np.zeros(8), np.full(30, 0.5)]
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * DT)])
    R = np.stack([x, np.zeros(v.size)], axis=1)
    P = np.tile([[4.0, 0.0]], (v.size, 1, 1))
    row = trial_metrics(_trajectory(R, np.zeros(v.size), v, P))
    assert row["frozen"] and row["freeze_events"] == 1
    assert row["collision"] and row["collision_people"] and not row["collision_wall"]
    assert row["collision_at_fault"] and row["walk_ins"] == 0
    assert not row["success_collision_free"]
    assert row["no_admissible_steps"] >= 1
    # the planner's own flags are not read: a planner claiming 'frozen' at every step
    # changes nothing the environment reports
    claimed = trial_metrics(_trajectory(R, np.zeros(v.size), v, P, planner_flag=False))
    assert {k: claimed[k] for k in row if k != "infeasible_steps"} == \
        {k: row[k] for k in row if k != "infeasible_steps"}
