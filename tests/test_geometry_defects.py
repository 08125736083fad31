"""Issue 13 item 2 (and item 3's duplicate zones): each defect found by the hostile-input
review, as a test that failed before the tolerances became local and passes now.

Only public API that predates the fix is used, so the file also runs against the old code.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from comet_opt import cli
from comet_opt.core.params import CometParams
from comet_opt.core.types import Group, Person
from comet_opt.method.cohesion import group_cohesion, proximity
from comet_opt.method.groups import classify_groups, compatible
from comet_opt.solvers import DeviationProblem
from comet_opt.solvers.exact import solve, verify
from comet_opt.solvers.programs import stages

WALL = [[0.5, -3], [3, -3], [3, 3], [0.5, 3]]          # x >= 0.5 in front of the robot
BEHIND = [[-3, -3], [0.5, -3], [0.5, 3], [-3, 3]]      # x <= 0.5, holds the robot


def square(cx, cy, half):
    return [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
            [cx - half, cy + half]]


# -- tolerances scaled with the farthest coordinate -----------------------------------------
def test_a_far_goal_does_not_hide_a_half_metre_intrusion():
    # r = 1; the zone's left edge at x = 0.5 cuts 0.5 m into the circle at phi = 0
    near = DeviationProblem.build([0, 0], [1, 0], [10, 0], 1.0, [WALL], [3.0])
    far = DeviationProblem.build([0, 0], [1, 0], [1e9, 0], 1.0, [WALL], [3.0])
    assert solve(near).mode == "avoid"
    assert solve(far).mode == "avoid"
    assert solve(far).phi == pytest.approx(math.pi / 3, abs=1e-9)


def test_an_unrelated_far_zone_does_not_hide_an_intrusion():
    far_zone = square(1e9, 1e9, 1.0)
    p = DeviationProblem.build([0, 0], [1, 0], [10, 0], 1.0, [WALL, far_zone], [3.0, None])
    r = solve(p)
    assert r.mode == "avoid" and r.phi == pytest.approx(math.pi / 3, abs=1e-9)


def test_a_millimetre_intrusion_counts_at_utm_coordinates():
    c = np.array([512345.25, 5412345.5])          # UTM easting / northing (m)
    zone = (c + np.array([[1.0 - 1e-3, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0 - 1e-3, 1.0]]))
    p = DeviationProblem.build(c, [1.0, 0.0], c + [10.0, 0.0], 1.0, [zone], [3.0])
    r = solve(p)
    assert r.mode == "avoid" and abs(r.phi) > 1e-3
    # and the same problem at the origin gives the same answer
    q = DeviationProblem.build([0, 0], [1.0, 0.0], [10.0, 0.0], 1.0, [zone - c], [3.0])
    assert solve(q).mode == "avoid"
    assert r.phi == pytest.approx(solve(q).phi, abs=1e-6)


def test_path_mode_is_blocked_wherever_endpoint_mode_is():
    # the robot stands inside a zone with a radius below the old tolerance (1e-9 * 1e4 m)
    c = np.array([1e4, 1e4])
    zone = c + np.array(square(0.0, 0.0, 1.0))
    args = (c, [1e-6, 0.0], c + [5.0, 0.0], 1.0, [zone], [2.0])
    end = solve(DeviationProblem.build(*args, constraint="endpoint"))
    path = solve(DeviationProblem.build(*args, constraint="path"))
    assert end.mode == "fallback"
    assert path.mode == "fallback"


# -- the last bit deciding ------------------------------------------------------------------
def _ulps(x: float, k: int) -> float:
    for _ in range(abs(k)):
        x = math.nextafter(x, math.inf if k > 0 else -math.inf)
    return x


@pytest.mark.parametrize("k", [-3, -2, -1, 1, 2, 3])
def test_the_shared_cut_of_touching_zones_survives_one_ulp_changes(k):
    for vel, hor in (((_ulps(0.5, k), 0.0), 2.0), ((0.5, 0.0), _ulps(2.0, k)),
                     ((0.5, _ulps(0.0, k)), 2.0)):
        p = DeviationProblem.build([0, 0], vel, [8, 1], hor, [WALL, BEHIND], [4.2, 2.0])
        r = solve(p)
        assert r.mode == "avoid" and r.phi == pytest.approx(math.pi / 3, abs=1e-9)
        free = r.certificate.free_intervals()
        assert len(free) == 2 and all(lo == hi for lo, hi in free), free
        assert verify(p, r).ok


def test_side_by_side_pairs_at_one_velocity_are_grouped():
    """Eq. 6 with equal velocities holds with equality: it must never fail on rounding."""
    rng = np.random.default_rng(13)
    params = CometParams()
    failures = 0
    for i in range(2000):
        p = rng.uniform(-10, 10, 2) + (1e6 * rng.integers(-3, 4, 2) if i % 2 else 0.0)
        speed = rng.uniform(0.3, 1.6)
        a = rng.uniform(-math.pi, math.pi)
        v = speed * np.array([math.cos(a), math.sin(a)])
        side = np.array([-v[1], v[0]]) / speed * rng.uniform(0.3, 1.2)
        failures += not compatible(Person(1, p, v), Person(2, p + side, v), params)
    assert failures == 0


def test_eq6_does_not_flip_with_one_ulp_of_velocity():
    rng = np.random.default_rng(5)
    params = CometParams()
    for _ in range(300):
        p = rng.uniform(-5, 5, 2)
        v = rng.uniform(0.3, 1.2, 2)
        q = p + rng.uniform(-1, 1, 2)
        base = compatible(Person(1, p, v), Person(2, q, v), params)
        assert base
        for k in (-1, 1):
            w = np.array([_ulps(float(v[0]), k), _ulps(float(v[1]), -k)])
            assert compatible(Person(1, p, v), Person(2, q, w), params) == base


# -- coincident people ----------------------------------------------------------------------
def test_coincident_people_are_a_group_with_finite_proximity():
    a = Person(1, [3.0, 0.2], [0.0, -1.0])
    b = Person(2, [3.0, 0.2], [0.0, -1.0])
    grouping = classify_groups([a, b])
    assert grouping.groups == [(1, 2)]
    C = group_cohesion(Group((a, b)), [a, b])
    assert math.isfinite(C.C_p) and C.C_p > 0
    assert math.isfinite(proximity([[1.0, 1.0], [1.0, 1.0], [2.0, 1.0]], 1.0))


def test_plan_accepts_two_people_at_one_spot(tmp_path, capsys):
    scene = {"robot": {"position": [0, 0], "heading": 0.0, "velocity": [0.5, 0.0],
                       "goal": [10, 0]},
             "people": [{"id": 1, "position": [3, 0.2], "velocity": [0, -1]},
                        {"id": 2, "position": [3, 0.2], "velocity": [0, -1]}]}
    f = tmp_path / "scene.json"
    f.write_text(json.dumps(scene))
    assert cli.main(["plan", str(f)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [g["members"] for g in out["groups"]] == [[1, 2]]


# -- duplicate zones (issue 13 item 3) ------------------------------------------------------
def test_duplicate_zones_are_merged_before_a_program_is_built():
    z = [[2, -1], [3, -1], [3, 1], [2, 1]]
    p = DeviationProblem.build([0, 0], [1.0, 0], [8, 0.2], 2.5, [z] * 1000, [4.2] * 1000)
    st = stages(p)
    assert [s.kind for s in st] == ["avoid", "fallback"]
    assert len(st[0].others) == 1 and st[1].zone == 0
    # near-duplicates (within the tolerance) are one zone too
    q = DeviationProblem.build([0, 0], [1.0, 0], [8, 0.2], 2.5,
                               [z, (np.array(z) + 1e-13).tolist()], [4.2, None])
    assert len(stages(q)[0].others) == 1
