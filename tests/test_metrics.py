"""SPEC §7 metrics on hand-made trajectories with known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.evaluation.metrics import (
    average_deviation_deg,
    freeze_events,
    freeze_mask,
    group_intrusions,
    min_gap,
    normalized_path_length,
    path_length,
    smoothness,
    success,
    time_to_goal,
)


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


def test_freeze_mask_counts_no_command_and_long_stops_only():
    dt = 0.2
    speed = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5, 0.0])
    admissible = np.ones(12, bool)
    admissible[1] = False
    at_goal = np.zeros(12, bool)
    at_goal[-1] = True                       # stopped at the goal: not frozen
    f = freeze_mask(speed, admissible, at_goal, dt, static_speed=0.1, min_duration=1.0)
    # step 1: no admissible command; steps 2-6: 5 x 0.2 s = 1 s stopped; 8-9: 0.4 s (not)
    assert f.tolist() == [False, True, True, True, True, True, True, False, False, False,
                          False, False]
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
