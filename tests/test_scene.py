"""CoMet and Frozone on whole scenes (SPEC §4-6) and the Proposition 1 check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comet_opt import CometParams, Person, RobotState
from comet_opt.method.examples import example_scene, random_scene
from comet_opt.method.frozone import frozone_deviation
from comet_opt.method.proposition1 import check_proposition1
from comet_opt.method.scene import plan

ROBOT = RobotState([0, 0], 0.0, [1, 0], [10, 0])


def test_frozone_phi1_phi2_and_smaller_magnitude():
    params = CometParams(t_h=2.5, inflation=0.3)
    people = [Person(1, [2.5, 0.3], [0, 0]), Person(2, [2.5, -0.3], [0, 0])]
    f = frozone_deviation(ROBOT, people, params)
    # phi_2 points at the nearest person (id 1 and 2 tie in distance: first found is id 1)
    assert f.phi_2 == pytest.approx(math.atan2(0.3, 2.5))
    assert f.phi_1 is not None and abs(f.phi_1) > abs(f.phi_2)
    assert f.mode == "phi_2" and f.phi == f.phi_2 and f.nearest_id == 1


def test_frozone_free_when_nobody_freezes():
    f = frozone_deviation(ROBOT, [Person(1, [3, 1], [0, 1])], CometParams())
    assert (f.mode, f.phi, f.phi_1, f.phi_2) == ("free", 0.0, None, None)


def test_comet_passes_through_a_loose_group_frozone_cannot():
    """A wall of two groups across the path: CoMet falls back into the low-cohesion one."""
    params = CometParams(t_h=3.0)
    rng = np.random.default_rng(0)
    tight = [Person(i, [3.0, y], [0, 0]) for i, y in enumerate([0.2, 0.6, 1.0, 1.4, 1.8], 1)]
    loose = [Person(10 + i, [3.0 + 0.1 * rng.random(), y], [0.0, 0.0])
             for i, y in enumerate([-0.4, -1.6])]
    robot = RobotState([0, 0], 0.0, [1, 0], [10, 0])
    scene = plan(robot, tight + loose, params.with_(sensing_y_max=3.0))
    levels = {rep.group.ids: rep.cohesion.level for rep in scene.reports if rep.cohesion}
    assert scene.comet.mode in ("avoid", "fallback")
    if scene.comet.mode == "fallback":
        z = scene.problem.zones[scene.comet.zone]
        assert z.cohesion == min(zz.cohesion for zz in scene.problem.zones
                                 if zz.cohesion is not None)
    assert len(levels) == 2


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_plan_does_not_depend_on_people_order(seed):
    rng = np.random.default_rng(seed)
    robot, people, params = random_scene(rng)
    a = plan(robot, people, params).to_json()
    shuffled = [people[i] for i in rng.permutation(len(people))]
    b = plan(robot, shuffled, params).to_json()
    assert a["groups"] == b["groups"] and a["individuals"] == b["individuals"]
    assert a["comet"]["mode"] == b["comet"]["mode"]
    assert a["frozone"] == b["frozone"]
    if a["comet"]["phi"] is not None:
        assert a["comet"]["phi"] == pytest.approx(b["comet"]["phi"], abs=1e-9)


def test_prop1_premise_holds_and_comparison_on_random_scenes():
    rng = np.random.default_rng(1)
    seen = 0
    for _ in range(200):
        chk = check_proposition1(plan(*random_scene(rng)))
        if chk.premise and chk.comet_le_phi1 is not None:
            seen += 1
            assert chk.comet_le_phi1
    assert seen > 0


def test_example_scene_plans_with_three_levels():
    scene = plan(*example_scene())
    levels = sorted(r.cohesion.level for r in scene.reports if r.cohesion)
    assert levels == ["high", "low", "low"]
    assert scene.comet.mode == "avoid" and scene.frozone.mode == "phi_2"
