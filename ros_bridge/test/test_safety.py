"""comet_opt_ros.safety and .tracking: limits, watchdog, e-stop, tracker, bounded people."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from comet_opt.models.profiles import PROFILES, RobotProfile
from comet_opt_ros.safety import (
    EmergencyStopLatch,
    Watchdog,
    approach_speed,
    limit_command,
)
from comet_opt_ros.tracking import PoseArrayTracker, PoseTrackerSettings, bound_detections

ROS_DIR = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROS_DIR / "config").glob("*.yaml"))


# -- tracker -----------------------------------------------------------------------------------
def test_tracker_keeps_ids_and_estimates_velocity_in_any_order():
    tr = PoseArrayTracker(PoseTrackerSettings(gate=0.8))
    rng = np.random.default_rng(3)
    P0 = np.array([[1.0, 0.0], [1.0, 1.0], [4.0, -1.0]])
    V = np.array([[0.5, 0.0], [0.0, -0.3], [-1.0, 0.2]])
    ids = None
    for k in range(30):
        t = 0.1 * k
        P = P0 + V * t
        order = rng.permutation(3)
        people = tr.step(t, P[order])
        got = {p.id: p for p in people}
        if ids is None:
            ids = {tuple(P0[order[j]]): people[j].id for j in range(3)}
            assert sorted(got) == [1, 2, 3]
        assert sorted(got) == [1, 2, 3]
    for j in range(3):
        p = got[ids[tuple(P0[j])]]
        np.testing.assert_allclose(p.velocity, V[j], atol=1e-6)
        np.testing.assert_allclose(p.position, P0[j] + V[j] * 2.9, atol=1e-6)


def test_tracker_new_tracks_static_then_dropped_after_max_age():
    tr = PoseArrayTracker(PoseTrackerSettings(max_age=0.5))
    (p,) = tr.step(0.0, [[0.0, 0.0]])
    assert p.id == 1 and p.speed == 0.0
    (q,) = tr.step(0.1, [[5.0, 0.0]])          # outside the gate: a new person
    assert q.id == 2
    (r,) = tr.step(1.0, [[0.05, 0.0]])         # person 1 was dropped after 0.5 s unseen
    assert r.id == 3
    with pytest.raises(ValueError, match="earlier"):
        tr.step(0.5, [[0.0, 0.0]])


def test_tracker_settings_name_the_field():
    with pytest.raises(ValueError, match="tracker.alpha"):
        PoseTrackerSettings(alpha=0.0)


# -- safety ------------------------------------------------------------------------------------
LIM = RobotProfile("test", max_v=0.46, max_omega=1.9, max_accel=1.0, max_alpha=2.0, radius=0.2,
                  max_reverse=0.1)


def test_limit_command_speed_and_acceleration():
    out = limit_command(2.0, -5.0, (0.0, 0.0), LIM, 0.05)
    assert (out.v, out.omega) == pytest.approx((0.05, -0.1))
    assert "speed" in out.clipped and "acceleration" in out.clipped
    out = limit_command(0.3, 0.2, (0.3, 0.15), LIM, 0.05)
    assert (out.v, out.omega, out.clipped) == (0.3, 0.2, "")
    assert limit_command(-0.2, 0.0, (0.0, 0.0), LIM, 0.05).v == 0.0     # no reverse
    # reversing, when allowed, down to the profile's max_reverse (the one robot model)
    assert limit_command(-0.05, 0.0, (0.0, 0.0), LIM, 0.5, allow_reverse=True).v == \
        pytest.approx(-0.05)
    assert limit_command(-0.2, 0.0, (0.0, 0.0), LIM, 0.5, allow_reverse=True).v == \
        pytest.approx(-0.1)


def test_limit_command_nan_brakes_within_limits():
    out = limit_command(float("nan"), 0.3, (0.4, 1.0), LIM, 0.05)
    assert out.clipped.startswith("nan")
    assert (out.v, out.omega) == pytest.approx((0.35, 0.9))


def test_limit_command_random_sequences_stay_within_limits():
    rng = np.random.default_rng(0)
    prev = (0.0, 0.0)
    for _ in range(2000):
        v, w = rng.normal(0, 2, 2)
        if rng.random() < 0.05:
            v = float("inf") if rng.random() < 0.5 else float("nan")
        out = limit_command(v, w, prev, LIM, 0.05)
        assert 0.0 <= out.v <= LIM.max_v and abs(out.omega) <= LIM.max_omega
        assert abs(out.v - prev[0]) <= LIM.max_accel * 0.05 + 1e-12
        assert abs(out.omega - prev[1]) <= LIM.max_alpha * 0.05 + 1e-12
        prev = (out.v, out.omega)


def test_approach_speed_brakes_to_rest_within_half_the_tolerance():
    tb2 = PROFILES["turtlebot2"]                  # 0.7 m/s, 0.3 m/s^2: 0.82 m to brake
    assert approach_speed(5.0, tb2, 0.3) == tb2.max_v
    assert approach_speed(0.15, tb2, 0.3) == 0.0 == approach_speed(0.0, tb2, 0.3)
    assert approach_speed(float("nan"), tb2, 0.3) == 0.0
    for d in (0.2, 0.3, 0.5, 0.9):
        v = approach_speed(d, tb2, 0.3)
        assert v * v / (2.0 * tb2.max_accel) == pytest.approx(min(d - 0.15, 0.7**2 / 0.6))
    # the TurtleBot 3 and 4 brake from top speed within half the tolerance: never capped
    # outside the tolerance (where the node plans)
    for name in ("turtlebot3_burger", "turtlebot3_waffle", "turtlebot4"):
        assert approach_speed(0.3, PROFILES[name], 0.3) == PROFILES[name].max_v


def test_watchdog_reasons():
    wd = Watchdog(odom_timeout=0.5, people_timeout=1.0)
    assert wd.reason(10.0, None, None) == "no odometry received yet"
    assert "no people" in wd.reason(10.0, 9.9, None)
    assert wd.reason(10.0, 9.8, 9.5) == ""
    assert wd.reason(10.0, 9.4, 9.5).startswith("odometry is 0.60 s old")
    assert wd.reason(10.0, 9.8, 8.5).startswith("people data are 1.50 s old")
    assert Watchdog(0.5, None).reason(10.0, 9.8, None) == ""


def test_emergency_stop_latches_until_false():
    e = EmergencyStopLatch()
    assert e.update(True) and e.latched
    assert not e.update(True) and e.latched
    assert e.update(False) and not e.latched


def test_watchdog_check_gives_the_kind():
    wd = Watchdog(odom_timeout=0.5, people_timeout=1.0)
    assert wd.check(10.0, None, None)[0] == "odometry"
    assert wd.check(10.0, 9.4, 9.9)[0] == "odometry"
    assert wd.check(10.0, 9.9, 8.0)[0] == "people"
    assert wd.check(10.0, 9.9, 9.9) == ("", "")


# -- bounded work per people message -----------------------------------------------------------
def test_bound_detections_range_cap_duplicates_and_counts():
    rng = np.random.default_rng(0)
    far = rng.uniform(20, 100, (10_000, 2))
    near = np.array([[1.0, 0.0], [1.0, 0.0], [1.0 + 1e-3, 0.0], [2.0, 1.0], [3.0, -1.0],
                     [np.nan, 0.0], [4.0, 4.0]])
    out = bound_detections(np.vstack([far, near]), (0.0, 0.0), 8.0, 3, merge_distance=0.05)
    assert out.received == 10_007 and out.non_finite == 1
    assert out.beyond_range == 10_000
    assert out.over_cap == 3                      # 6 in range, the 3 nearest kept ...
    assert out.merged == 2                        # ... of which 2 duplicate the nearest
    np.testing.assert_array_equal(out.positions, [[1.0, 0.0]])
    assert "1 of 10007 people kept" in out.summary() and "duplicates merged" in out.summary()
    keep_all = bound_detections(near[:5], None, 8.0, 64)
    assert len(keep_all.positions) == 5 and keep_all.summary() == ""
