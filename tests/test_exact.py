"""The exact deviation solver (SPEC §6) against answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exact_paths import EXACT_SOLVERS

from comet_opt.solvers import DeviationProblem, ProblemError, Zone
from comet_opt.solvers.exact import verify

WALL = [[0.5, -3], [3, -3], [3, 3], [0.5, 3]]          # x >= 0.5 in front of the robot
BEHIND = [[-3, -3], [0.5, -3], [0.5, 3], [-3, 3]]      # x <= 0.5, holds the robot


@pytest.fixture(params=EXACT_SOLVERS)
def solve(request):
    """Each test runs with the numpy reference and with the compiled kernel."""
    return request.param


def problem(zones, cohesions=None, goal=(8, 1), velocity=(0.5, 0), horizon=2.0, **kw):
    return DeviationProblem.build([0, 0], velocity, goal, horizon, zones, cohesions, **kw)


@pytest.mark.parametrize("constraint", ["endpoint", "path"])
def test_free_when_current_trajectory_enters_no_zone(constraint, solve):
    p = problem([[[2, -1], [3, -1], [3, 1], [2, 1]]], [4.2], constraint=constraint)
    r = solve(p)
    assert r.mode == "free" and r.phi == 0.0
    assert r.target == pytest.approx([1.0, 0.0])
    assert r.objective == pytest.approx(math.hypot(7, 1))
    assert verify(p, r).ok
    # the certificate of an early "free" answer is computed on demand
    assert len(r.certificate.cuts) == 0 and r.certificate.free_intervals() == [(-math.pi, math.pi)]


@pytest.mark.parametrize("constraint", ["endpoint", "path"])
def test_avoid_goes_to_the_nearest_free_end(constraint, solve):
    # r = 1: the circle is inside x > 0.5 for |phi| < 60 deg; goal direction 7.1 deg is blocked.
    p = problem([WALL], [4.2], constraint=constraint)
    r = solve(p)
    assert r.mode == "avoid"
    assert r.phi == pytest.approx(math.pi / 3, abs=1e-12)
    assert r.target == pytest.approx([0.5, math.sqrt(3) / 2])
    assert r.objective == pytest.approx(math.hypot(7.5, 1 - math.sqrt(3) / 2))
    assert verify(p, r).ok
    free = r.certificate.free_intervals()
    assert len(free) == 1 and free[0] == pytest.approx((math.pi / 3, -math.pi / 3))


def test_path_mode_blocks_a_thin_wall_the_endpoint_jumps_over(solve):
    thin = [[0.4, -0.2], [0.6, -0.2], [0.6, 0.2], [0.4, 0.2]]
    assert solve(problem([thin], goal=(10, 0))).mode == "free"
    p = problem([thin], goal=(10, 0), constraint="path")
    r = solve(p)
    # shadow of the near corners (0.4, +-0.2): +-atan(0.5); tie -> phi > 0 (SPEC §6)
    assert r.mode == "avoid"
    assert r.phi == pytest.approx(math.atan2(0.2, 0.4), abs=1e-12)
    assert verify(p, r).ok


def test_goal_behind_the_robot(solve):
    p = problem([WALL], goal=(-5, 0))
    r = solve(p)
    assert r.mode == "avoid" and r.phi == pytest.approx(math.pi)
    assert r.target == pytest.approx([-1.0, 0.0])
    assert verify(p, r).ok
    # with nothing in front the robot keeps going, even if the goal is behind (mode free)
    assert solve(problem([], goal=(-5, 0))).mode == "free"


def test_goal_at_the_robot_prefers_the_smallest_deviation(solve):
    p = DeviationProblem.build([0, 0], [1, 0], [0, 0], 1.0, [WALL])
    r = solve(p)
    assert r.mode == "avoid" and r.phi == pytest.approx(math.pi / 3)   # tie -> positive


def ring_of_zones(cohesions):
    """Four overlapping rectangles that cover the circle of radius 1 around the origin."""
    rects = [[[0.5, -2], [2, -2], [2, 2], [0.5, 2]],
             [[-2, 0.5], [2, 0.5], [2, 2], [-2, 2]],
             [[-2, -2], [-0.5, -2], [-0.5, 2], [-2, 2]],
             [[-2, -2], [2, -2], [2, -0.5], [-2, -0.5]]]
    return problem(rects, cohesions)


def test_whole_circle_blocked_by_individuals_is_infeasible(solve):
    p = ring_of_zones([None] * 4)
    r = solve(p)
    assert r.mode == "infeasible" and r.phi is None and r.target is None
    assert r.certificate.free_intervals() == []
    assert verify(p, r).ok


def test_fallback_enters_the_least_cohesive_group_zone(solve):
    p = ring_of_zones([5.0, 2.0, 7.0, 3.0])         # zone 1 (the one at y >= 0.5) is least
    r = solve(p)
    assert r.mode == "fallback" and r.zone == 1
    # inside zone 1 but not in the others' interiors: y >= 0.5 and -0.5 <= x <= 0.5
    assert r.target[1] >= 0.5 - 1e-12 and abs(r.target[0]) <= 0.5 + 1e-12
    # closest to the goal direction (7.1 deg): x = 0.5 on the circle, phi = 60 deg
    assert r.phi == pytest.approx(math.pi / 3)
    assert verify(p, r).ok


def test_fallback_cap_and_individuals(solve):
    p = ring_of_zones([5.0, 2.0, 7.0, None])
    capped = DeviationProblem(p.position, p.velocity, p.goal, p.horizon, p.zones,
                              fallback_max_cohesion=1.0)
    assert solve(capped).mode == "infeasible"
    assert solve(p).zone == 1


def test_fallback_tries_the_next_candidate_when_the_first_misses_the_circle(solve):
    far = [[5, 5], [6, 5], [6, 6], [5, 6]]          # least cohesive, but off the circle
    rects = ring_of_zones([None] * 4).zones
    p = DeviationProblem([0, 0], [0.5, 0], [8, 1], 2.0,
                         (Zone(far, 0.5),) + tuple(Zone(z.vertices, c) for z, c in
                                                   zip(rects, [None, 4.0, None, None],
                                                       strict=True)))
    r = solve(p)
    assert r.mode == "fallback" and r.zone == 2
    assert verify(p, r).ok


def test_touching_zones_leave_the_seam_free_in_endpoint_mode(solve):
    # WALL and BEHIND share the edge x = 0.5; the robot is inside BEHIND.
    p = problem([WALL, BEHIND], [4.2, 2.0])
    r = solve(p)
    assert r.mode == "avoid" and r.phi == pytest.approx(math.pi / 3)
    assert [a == b for a, b in r.certificate.free_intervals()] == [True, True]
    assert verify(p, r).ok
    # in path mode the segment starts inside BEHIND: everything blocked -> fallback into it
    q = problem([WALL, BEHIND], [4.2, 2.0], constraint="path")
    rq = solve(q)
    assert rq.mode == "fallback" and rq.zone == 1 and rq.phi == pytest.approx(math.pi / 3)
    assert verify(q, rq).ok


def test_zone_without_interior_blocks_nothing(solve):
    for degenerate in ([[1.0, 0.0]], [[1.0, -1.0], [1.0, 1.0]]):
        p = problem([degenerate], [3.0], constraint="path")
        assert not p.zones[0].has_interior
        assert solve(p).mode == "free"


def test_point_on_the_boundary_is_not_blocked(solve):
    # the target (1, 0) lies exactly on the zone's left edge
    p = problem([[[1, -1], [2, -1], [2, 1], [1, 1]]], [3.0])
    assert solve(p).mode == "free"


def test_verify_rejects_wrong_answers(solve):
    p = problem([WALL], [4.2])
    r = solve(p)
    for phi in (r.phi + 0.05, 0.0, -math.pi / 3):
        bad = type(r)(r.mode, phi, p.point(phi), None, float(p.objective(phi)))
        assert not verify(p, bad).ok
    assert not verify(p, type(r)("free", 0.0, p.point(0.0), None, 1.0)).ok
    assert not verify(p, type(r)("infeasible", None, None, None, None)).ok


@pytest.mark.parametrize("field,kwargs", [
    ("robot.velocity", {"velocity": (0, 0)}),
    ("horizon", {"horizon": 0.0}),
    ("horizon", {"horizon": float("nan")}),
    ("constraint", {"constraint": "segment"}),
])
def test_problem_errors_name_the_field(field, kwargs):
    with pytest.raises(ProblemError, match=field):
        problem([WALL], **kwargs)


def test_zone_polygon_errors():
    with pytest.raises(ProblemError, match="polygon"):
        Zone(np.zeros((0, 2)))
    with pytest.raises(ProblemError, match="polygon"):
        Zone([[0, float("inf")]])
    with pytest.raises(ProblemError, match="cohesion"):
        Zone([[0, 0], [1, 0], [0, 1]], float("nan"))


def test_certificate_blocked_intervals_per_zone(solve):
    p = problem([WALL, [[-3, -3], [-2, -3], [-2, 3], [-3, 3]]], [4.2, 1.0])
    cert = solve(p).certificate
    blocked = cert.blocked_intervals()
    assert blocked[0] == [pytest.approx((-math.pi / 3, math.pi / 3))]
    assert blocked[1] == []                       # x <= -2 never meets the circle of radius 1
    assert cert.to_json()["free_intervals"]
