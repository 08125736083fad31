"""Models for the MPC (issue 4): unicycle kinematics, robot profiles, pedestrian prediction."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from comet_opt.core.params import CometParams
from comet_opt.core.types import Group, Person
from comet_opt.method.freezing_zone import group_zone
from comet_opt.models import (
    PROFILES,
    RobotProfile,
    Unicycle,
    ZoneForecast,
    get_profile,
    load_profile_yaml,
    predict_positions,
    predict_zones,
)

PROFILE_DIR = __import__("pathlib").Path(__file__).resolve().parents[1] / "models" / "profiles"


# -- unicycle ---------------------------------------------------------------------------------
def test_straight_line_is_exact():
    m = Unicycle(0.1)
    x = m.step([1.0, 2.0, 0.5, 0.4, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(x, [1.0 + 0.04 * np.cos(0.5), 2.0 + 0.04 * np.sin(0.5), 0.5,
                                   0.4, 0.0], atol=1e-15)


def test_constant_turn_follows_the_circle():
    # v, omega constant: the robot stays on the circle of radius v / omega.
    v, w = 0.3, 1.2
    for integ in ("rk4", "exact"):
        m = Unicycle(0.1, integ)
        X = m.rollout([0, 0, 0, v, w], np.zeros((50, 2)))
        centre = np.array([0.0, v / w])
        r = np.hypot(*(X[:, :2] - centre).T)
        np.testing.assert_allclose(r, v / w, atol=1e-6 if integ == "rk4" else 1e-12)


def test_rk4_matches_exact_with_accelerations():
    x = np.array([0.3, -0.2, 1.0, 0.2, -0.5])
    u = np.array([0.8, 2.0])
    a = Unicycle(0.1, "rk4").step(x, u)
    b = Unicycle(0.1, "exact").step(x, u)
    np.testing.assert_allclose(a, b, atol=1e-6)
    # speeds and heading are exact in both (linear / quadratic in time)
    np.testing.assert_allclose(b[2:], [1.0 - 0.05 + 0.01, 0.28, -0.3], atol=1e-12)


@pytest.mark.parametrize("integ", ["rk4", "exact"])
def test_symbolic_step_equals_numeric(integ):
    m = Unicycle(0.1, integ)
    F = m.function()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u = rng.normal(size=5), rng.normal(size=2)
        np.testing.assert_allclose(np.asarray(F(x, u)).ravel(), m.step(x, u), atol=1e-13)
    xs = ca.MX.sym("x", 5)
    assert isinstance(m.step(xs, ca.MX.sym("u", 2)), ca.MX)


def test_unicycle_validates():
    with pytest.raises(ValueError, match="dt"):
        Unicycle(0.0)
    with pytest.raises(ValueError, match="integrator"):
        Unicycle(0.1, "euler")


# -- profiles ---------------------------------------------------------------------------------
def test_builtin_profiles_carry_notes_values():
    assert set(PROFILES) == {"turtlebot4", "turtlebot4_safe", "turtlebot3_burger",
                             "turtlebot3_waffle", "turtlebot2"}
    tb4, safe = get_profile("turtlebot4"), get_profile("turtlebot4_safe")
    assert (tb4.max_v, tb4.max_omega, tb4.cmd_type, tb4.cmd_topic) == \
        (0.46, 1.9, "TwistStamped", "/cmd_vel")
    assert safe.max_v == 0.31
    b, w = get_profile("turtlebot3_burger"), get_profile("turtlebot3_waffle")
    assert (b.max_v, b.max_omega, w.max_v, w.max_omega) == (0.22, 2.84, 0.26, 1.82)
    k = get_profile("turtlebot2")
    assert (k.max_v, k.max_omega, k.max_accel, k.max_alpha, k.cmd_type, k.cmd_topic) == \
        (0.7, 3.14, 0.3, 3.5, "Twist", "commands/velocity")
    for p in PROFILES.values():
        assert "NOTES" in p.source
        assert p.max_accel > 0 and p.max_alpha > 0 and p.radius > 0


def test_unknown_profile_lists_known_names():
    with pytest.raises(KeyError, match="turtlebot4"):
        get_profile("roomba")


def test_profiles_are_read_only():
    with pytest.raises(TypeError):
        PROFILES["x"] = PROFILES["turtlebot4"]  # type: ignore[index]


def test_load_profile_yaml_example():
    p = load_profile_yaml(PROFILE_DIR / "example_robot.yaml")
    assert isinstance(p, RobotProfile)
    assert (p.name, p.max_v, p.max_alpha, p.cmd_type) == ("example_robot", 0.5, 2.0,
                                                          "TwistStamped")
    assert p.max_reverse == 0.1


def test_max_reverse_is_optional_and_validated():
    p = RobotProfile("r", 0.5, 1.0, 1.0, 1.0, 0.2)
    assert p.max_reverse == 0.0
    for prof in PROFILES.values():
        assert 0.0 < prof.max_reverse <= prof.max_v and "reverse" in prof.source
    with pytest.raises(ValueError, match="max_reverse"):
        RobotProfile("r", 0.5, 1.0, 1.0, 1.0, 0.2, max_reverse=0.6)
    with pytest.raises(ValueError, match="max_reverse"):
        RobotProfile("r", 0.5, 1.0, 1.0, 1.0, 0.2, max_reverse=-0.1)


@pytest.mark.parametrize("text, field", [
    ("name: r\nmax_v: 0.5\nmax_omega: 1\nmax_accel: 1\nmax_alpha: 1\n", "radius"),
    ("name: r\nmax_v: -1\nmax_omega: 1\nmax_accel: 1\nmax_alpha: 1\nradius: 0.2\n", "max_v"),
    ("name: r\nmax_v: 1\nmax_omega: 1\nmax_accel: 1\nmax_alpha: 1\nradius: 0.2\n"
     "cmd_type: Joy\n", "cmd_type"),
    ("name: r\nmax_v: 1\nmax_omega: 1\nmax_accel: 1\nmax_alpha: 1\nradius: 0.2\nwheels: 2\n",
     "wheels"),
])
def test_load_profile_yaml_names_bad_field(tmp_path, text, field):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=field):
        load_profile_yaml(f)


# -- pedestrians ------------------------------------------------------------------------------
def _group():
    return Group((Person(1, [3.0, 1.0], [0.0, -1.0]), Person(2, [3.5, 1.2], [0.2, -0.6])))


def test_comet_prediction_uses_group_mean_velocity():
    g = _group()
    P = predict_positions(g, 2.0, "comet")
    np.testing.assert_allclose(P, g.positions + 2.0 * np.array([0.1, -0.8]))
    F = predict_positions(g, 2.0, "frozone")
    np.testing.assert_allclose(F, g.positions + 2.0 * g.velocities)


def test_predict_zones_stage0_is_the_planner_zone():
    params = CometParams()
    g = _group()
    stages = predict_zones([g], 20, 0.1, params, cohesions=[4.0])
    assert len(stages) == 21 and len(stages[0]) == 1
    ref = group_zone(g, params, 4.0)
    np.testing.assert_allclose(stages[0][0].vertices, ref.vertices)
    assert stages[5][0].cohesion == 4.0


def test_comet_zones_translate_rigidly_frozone_zones_do_not():
    params = CometParams()
    g = _group()
    comet = predict_zones([g], 10, 0.1, params)
    shift = 10 * 0.1 * g.mean_velocity
    def vset(v):
        return sorted(map(tuple, np.round(v, 9)))

    assert vset(comet[10][0].vertices) == vset(comet[0][0].vertices + shift)
    froz = predict_zones([g], 10, 0.1, params, method="frozone")
    area0, area10 = froz[0][0].shape.area, froz[10][0].shape.area
    assert abs(area10 - area0) > 1e-3  # members diverge: the hull changes shape
    # every member's own prediction lies inside its Frozone zone at every stage
    for k in (0, 5, 10):
        pts = predict_positions(g, params.t_h + 0.1 * k, "frozone")
        z = froz[k][0]
        assert np.all(pts @ z.A.T - z.b <= 1e-9)


def test_zone_forecast_translating_matches_predicted_zones():
    params = CometParams()
    g = _group()
    stages = predict_zones([g], 8, 0.1, params)
    a = ZoneForecast.from_zones(stages)
    b = ZoneForecast.translating(stages[0], [g.mean_velocity], 8, 0.1)
    pts = np.random.default_rng(0).uniform(0, 5, (300, 2))
    for k in range(9):
        np.testing.assert_allclose(a.signed_distance(k, pts), b.signed_distance(k, pts),
                                   atol=1e-12)


def test_predict_zones_validates():
    with pytest.raises(ValueError, match="method"):
        predict_zones([_group()], 3, 0.1, method="sfm")
    with pytest.raises(ValueError, match="cohesions"):
        predict_zones([_group()], 3, 0.1, cohesions=[1.0, 2.0])
