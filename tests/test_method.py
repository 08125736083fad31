"""Groups (SPEC §2), cohesion (§3), potentially freezing people and zones (§4-5) by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comet_opt import CometParams, Face, Group, Person, RobotState
from comet_opt.core.params import ParamsError
from comet_opt.method.cohesion import (
    cohesion_level,
    face_angle,
    group_cohesion,
    interacting,
    interaction,
    proximity,
)
from comet_opt.method.freezing_zone import (
    frozone_zone,
    group_is_potentially_freezing,
    group_zone,
    inflate,
    inflation_polygon,
    potentially_freezing_people,
    to_robot_frame,
)
from comet_opt.method.groups import classify_groups, compatible

P = CometParams()


def person(i, x, y, vx=0.0, vy=0.0, face=None):
    return Person(i, [x, y], [vx, vy], face)


# --- groups ---------------------------------------------------------------------------------
def test_parallel_walkers_within_gamma_are_a_group():
    a, b = person(1, 0, 0, 1, 0), person(2, 0, 1, 1, 0)
    assert compatible(a, b, P)
    assert classify_groups([a, b], P).groups == [(1, 2)]


def test_diverging_walkers_are_not_a_group_converging_are():
    a = person(1, 0, 0, 1, -0.2)
    assert not compatible(a, person(2, 0, 1, 1, 0.2), P)     # eq. 6 fails
    assert compatible(a, person(2, 0, 1, 1, -0.3), P)


def test_distance_threshold_is_inclusive_and_static_rules():
    assert compatible(person(1, 0, 0), person(2, 1.5, 0), P)             # |d| = gamma
    assert not compatible(person(1, 0, 0), person(2, 1.51, 0), P)
    assert not compatible(person(1, 0, 0), person(2, 1, 0, 1, 0), P)      # static + moving


def test_complete_linkage_chain_and_order_independence():
    people = [person(1, 0, 0), person(2, 1.2, 0), person(3, 2.4, 0), person(4, 8, 8)]
    g = classify_groups(people, P)
    # 1-3 are 2.4 m apart: complete linkage never puts all three together
    assert all(len(grp) == 2 for grp in g.groups) and len(g.groups) == 1
    assert 4 in g.individuals
    rng = np.random.default_rng(0)
    for _ in range(10):
        shuffled = [people[i] for i in rng.permutation(len(people))]
        assert classify_groups(shuffled, P) == g


def test_heading_rule_splits_crossing_pairs():
    a, b = person(1, 0, 0, 1, 0), person(2, 1, 0.5, 0.2, -0.98)   # converging at ~80 deg
    assert compatible(a, b, P)
    assert not compatible(a, b, P.with_(rule="heading"))


def test_duplicate_ids_are_rejected():
    with pytest.raises(ValueError, match="ids"):
        classify_groups([person(1, 0, 0), person(1, 1, 0)], P)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_every_pair_in_a_group_satisfies_eqs_5_6(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 15))
    people = [person(i, *rng.uniform(0, 5, 2), *(rng.normal(0, 0.7, 2) * (rng.random() > 0.3)))
              for i in range(n)]
    g = classify_groups(people, P)
    by = {p.id: p for p in people}
    for grp in g.groups:
        for i in grp:
            for j in grp:
                if i < j:
                    assert compatible(by[i], by[j], P)
    assert sorted([i for grp in g.groups for i in grp] + g.individuals) == list(range(n))


# --- cohesion -------------------------------------------------------------------------------
def test_proximity_eq8_ordered_pairs():
    assert proximity([[0, 0], [1, 0]], 1.0) == pytest.approx(1.0)            # 2 / (2 * 1)
    tri = [[0, 0], [2, 0], [1, math.sqrt(3)]]
    assert proximity(tri, 1.0) == pytest.approx(3 / 12)


def test_walking_eq9_and_static_group():
    a, b = person(1, 0, 0, 1, 0), person(2, 0, 1, 1, 0)
    others = [person(3, 5, 5, 2, 0), person(4, 6, 6)]
    c = group_cohesion(Group((a, b)), [a, b] + others, P)
    assert c.C_w == pytest.approx(1.0)                      # mean all 1.0 / group 1.0
    s1, s2 = person(1, 0, 0), person(2, 0, 1)
    assert group_cohesion(Group((s1, s2)), [s1, s2] + others, P).C_w == pytest.approx(3.0)
    assert group_cohesion(Group((a, b)), [a, b], P, velocities_sensed=False).C_w == 0.0


def test_interaction_eq11_terms():
    facing = (Face([0, 0, 1.6], [1, 0, 0]), Face([2, 0, 1.6], [-1, 0, 0]))
    assert face_angle(*facing) == pytest.approx(0.0)
    assert interacting(*facing)
    assert interaction(facing, 1.0) == pytest.approx(1.0)     # K_i / 2 * (1 + 1)
    away = (Face([0, 0, 1.6], [-1, 0, 0]), Face([2, 0, 1.6], [1, 0, 0]))
    assert interaction(away, 1.0) == pytest.approx(-1.0)
    c30 = math.cos(math.radians(30))
    turned = (Face([0, 0, 1.6], [c30, 0.5, 0]), Face([2, 0, 1.6], [-1, 0, 0]))
    assert abs(face_angle(*turned)) == pytest.approx(math.radians(30))
    assert interaction(turned, 1.0) == pytest.approx(1 / c30)
    wide = (Face([0, 0, 1.6], [0, 1, 0]), Face([2, 0, 1.6], [-1, 0, 0]))   # 90 deg
    assert interaction(wide, 1.0) == 0.0
    assert interaction((facing[0], None), 1.0) == 0.0        # one face detected


def test_group_of_two_with_one_face_and_levels():
    a = person(1, 0, 0, face=Face([0, 0, 1.6], [1, 0, 0]))
    b = person(2, 1, 0)
    c = group_cohesion(Group((a, b)), [a, b], P)
    assert (c.C_p, c.C_w, c.C_s, c.C_i) == pytest.approx((1.0, 3.0, 1.0, 0.0))
    assert c.C_tot == pytest.approx(5.0) and c.level == "high"
    assert cohesion_level(2.99, P) == "low" and cohesion_level(3.0, P) == "medium"
    with pytest.raises(ValueError, match="two members"):
        group_cohesion(Group((a,)), [a], P)


def test_params_validation_names_the_field():
    with pytest.raises(ParamsError, match="params.gamma"):
        CometParams(gamma=-1)
    with pytest.raises(ParamsError, match="params.bogus"):
        CometParams.from_mapping({"bogus": 1})
    with pytest.raises(ParamsError, match="params.inflation_sides"):
        CometParams(inflation_sides=2)
    with pytest.raises(ParamsError, match="params.constraint"):
        CometParams(constraint="segment")


# --- potentially freezing people and zones ----------------------------------------------------
ROBOT = RobotState([0, 0], 0.0, [1, 0], [10, 0])


@pytest.mark.parametrize("x,y,vx,vy,expected", [
    (3, 1, 0, -1, True),       # crossing from the left
    (3, 1, 0, 1, False),       # walking away to the left
    (3, -1, 0, 1, True),       # crossing from the right
    (3, 0.2, -1, 0, True),     # head-on
    (3, 1.0, -1, 0, False),    # oncoming but not in the |y| < 0.5 lane
    (6, 0, -1, 0, False),      # beyond the sensing box
    (0.4, 0, 0, 0, False),     # too close (x <= 0.5)
    (3, 1.5, 0, 0, True),      # standing in the box (SPEC §4 choice)
])
def test_frozone_rules(x, y, vx, vy, expected):
    assert bool(potentially_freezing_people(ROBOT, [person(1, x, y, vx, vy)], P)) is expected


def test_rules_are_applied_in_the_robot_frame():
    robot = RobotState([0, 0], math.pi / 2, [0, 1], [0, 10])
    p = person(1, -1, 3, 1, 0)                     # robot frame (3, 1), moving (0, -1)
    assert to_robot_frame(p.position, robot) == pytest.approx(np.array([[3, 1]]))
    assert potentially_freezing_people(robot, [p], P) == [p]


def test_group_rule_uses_centroid_and_mean_velocity():
    g = Group((person(1, 3, 0.8, 0, -1), person(2, 3.5, 1.2, 0, -1)))
    assert group_is_potentially_freezing(ROBOT, g, P)
    far = Group((person(1, 7, 0.8, 0, -1), person(2, 7.5, 1.2, 0, -1)))
    assert not group_is_potentially_freezing(ROBOT, far, P)


def test_inflation_polygon_circumscribes_the_circle():
    poly = inflation_polygon(P)
    assert len(poly) == 8
    ang = np.arctan2(poly[:, 1], poly[:, 0]) % (2 * math.pi)
    assert np.sort(ang) == pytest.approx((2 * np.arange(8) + 1) * math.pi / 8)
    z = inflate(np.zeros((1, 2)), P)
    # every edge at distance `inflation` from the centre: the inscribed circle has that radius
    assert np.abs(z.b) == pytest.approx(np.full(8, P.inflation))


def test_point_and_segment_become_polygons_and_inclusion_is_preserved():
    assert inflate([[1, 1]], P).has_interior
    assert inflate([[0, 0], [1, 0]], P).has_interior
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 3, (7, 2))
    small, big = inflate(pts[:3], P), inflate(pts, P)
    assert big.shape.buffer(1e-9).contains(small.shape)


def test_group_zone_predicts_with_the_group_mean_velocity():
    g = Group((person(1, 3, 1, 0, -1), person(2, 3, 2, 0, -2)))
    z = group_zone(g, P.with_(inflation=0.0, t_h=1.0), 2.0)
    # mean velocity (0, -1.5): members go to (3, -0.5) and (3, 0.5): a segment, no interior
    assert not z.has_interior
    assert sorted(map(tuple, np.round(z.vertices, 9))) == [(3.0, -0.5), (3.0, 0.5)]
    fz = frozone_zone(list(g.members), P.with_(inflation=0.0))
    # Frozone moves each person with their own velocity: both land on (3, 0)
    assert np.round(fz.vertices, 9).tolist() == [[3.0, 0.0]]
