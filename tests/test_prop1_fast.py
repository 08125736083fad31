"""The compiled Proposition 1 check (``comet-opt prop1 --random``) against the scene pipeline:
the same scenes from the same generator stream, the same verdicts scene by scene, on random
scenes and on hostile ones (ties, coincident people, points on thresholds)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from comet_opt.cli import main  # noqa: E402
from comet_opt.core.params import CometParams  # noqa: E402
from comet_opt.core.types import Face, Person, RobotState  # noqa: E402
from comet_opt.method import proposition1_fast as F  # noqa: E402
from comet_opt.method.examples import random_scene  # noqa: E402
from comet_opt.method.proposition1 import check_proposition1  # noqa: E402
from comet_opt.method.scene import plan  # noqa: E402


def _nan(x):
    return math.nan if x is None else float(x)


def _same_angle(a, b):
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-12


def _reference(robot, people, params):
    c = check_proposition1(plan(robot, people, params))
    return (c.premise, -1 if c.comet_le_phi1 is None else int(c.comet_le_phi1),
            -1 if c.comet_le_froz is None else int(c.comet_le_froz),
            _nan(c.phi_com), _nan(c.phi_1), _nan(c.phi_froz))


def _mine(v, s):
    return (bool(v.premise[s]), int(v.le1[s]), int(v.lef[s]), float(v.phi_com[s]),
            float(v.phi_1[s]), float(v.phi_froz[s]))


def _agree(a, b):
    return a[:3] == b[:3] and all(_same_angle(x, y) for x, y in zip(a[3:], b[3:], strict=True))


def test_generator_draws_random_scene_bit_for_bit():
    rng = np.random.default_rng(11)
    ref = [random_scene(rng) for _ in range(400)]
    rng2 = np.random.default_rng(11)
    batch = F.scenes_of(F.draw_scenes(rng2, 400))
    assert rng.random() == rng2.random()             # the stream advanced identically
    for s, (R, PP, PRM) in enumerate(ref):
        r, pp, prm = F.scene_objects(batch, s)
        assert prm == PRM and r.heading == R.heading
        for a, b in ((r.position, R.position), (r.velocity, R.velocity), (r.goal, R.goal)):
            assert np.array_equal(a, b)
        assert [p.id for p in pp] == [p.id for p in PP]
        for a, b in zip(pp, PP, strict=True):
            assert np.array_equal(a.position, b.position)
            assert np.array_equal(a.velocity, b.velocity)
            assert (a.face is None) == (b.face is None)
            if a.face is not None:
                assert np.array_equal(a.face.orientation, b.face.orientation)
                assert np.array_equal(a.face.position, b.face.position)


@pytest.mark.parametrize("seed", [1, 2])
def test_fast_verdicts_equal_the_pipeline_on_random_scenes(seed):
    rng = np.random.default_rng(seed)
    N = 1500
    batch = F.scenes_of(F.draw_scenes(rng, N))
    v = F.check_scenes(batch)
    assert v.uncertain.sum() <= N // 100             # nearly everything decided fast
    kinds = set()
    for s in range(N):
        if v.uncertain[s]:
            continue
        ref = _reference(*F.scene_objects(batch, s))
        assert _agree(_mine(v, s), ref), (s, _mine(v, s), ref)
        kinds.add(ref[:3])
    # the sample covers premise true/false and both comparisons true/false/not applicable
    assert {k[0] for k in kinds} == {True, False}
    assert {k[1] for k in kinds} == {-1, 0, 1} and {k[2] for k in kinds} >= {0, 1}


def _person(i, x, y, vx=0.0, vy=0.0, face=None):
    return Person(i, [x, y], [vx, vy], None if face is None else Face([x, y, 1.6], face))


def _robot(x=0.0, y=0.0, heading=0.0, speed=1.1, goal=(10.0, 0.0)):
    return RobotState([x, y], heading, [speed * math.cos(heading), speed * math.sin(heading)],
                      list(goal))


def _hostile_scenes():
    P = CometParams().with_(t_h=2.0)                 # zones within reach of the robot
    out = []
    # two people at one spot (coincident hull points), standing and walking
    out.append((_robot(), [_person(1, 2.0, 0.3), _person(2, 2.0, 0.3)], P))
    out.append((_robot(), [_person(1, 2.0, 0.3, 0.0, -1.0), _person(2, 2.0, 0.3, 0.0, -1.0)],
                P))
    # a pair exactly gamma apart, and just inside / outside
    for d in (1.5, 1.5 - 1e-13, 1.5 + 1e-13, 1.4, 1.6):
        out.append((_robot(), [_person(1, 2.0, 0.2), _person(2, 2.0 + d, 0.2)], P))
    # speeds exactly at the static threshold
    out.append((_robot(), [_person(1, 2.0, 0.5, 0.1, 0.0), _person(2, 2.5, 0.5, 0.0, 0.0)], P))
    out.append((_robot(), [_person(1, 2.0, 0.5, 0.0, -0.1)], P))
    # on the sensing box (x = 0.5, x = 5.5, |y| = 2) and on the rule's lines (y = 0, 0.5)
    for x, y in ((0.5, 0.0), (5.5, 1.0), (3.0, 2.0), (3.0, -2.0), (3.0, 0.0), (3.0, 0.5)):
        out.append((_robot(), [_person(1, x, y)], P))
        out.append((_robot(), [_person(1, x, y, -1.0, 0.0)], P))
    # walking exactly at the rule's angles (-135, -45, 45, 135, 150 deg)
    for deg in (-135, -45, 45, 135, 150, -150):
        a = math.radians(deg)
        out.append((_robot(), [_person(1, 3.0, 0.8, math.cos(a), math.sin(a)),
                               _person(2, 3.0, -0.8, math.cos(a), math.sin(a))], P))
    # three people in a line (collinear hull points), a square (linkage ties), a lattice
    out.append((_robot(), [_person(1, 2.0, 0.0), _person(2, 2.5, 0.0), _person(3, 3.0, 0.0)], P))
    out.append((_robot(), [_person(1, 2.0, 0.0), _person(2, 3.0, 0.0), _person(3, 2.0, 1.0),
                           _person(4, 3.0, 1.0)], P))
    out.append((_robot(), [_person(1 + i + 4 * j, 1.0 + 0.7 * i, -1.0 + 0.7 * j)
                           for i in range(4) for j in range(3)], P))
    # two people equally near the robot (Frozone's nearest person is a tie)
    out.append((_robot(), [_person(1, 2.0, 1.0), _person(2, 2.0, -1.0)], P))
    # faces: facing each other, at exactly 45 deg, away (a pair off the axes)
    out.append((_robot(), [_person(1, 2.0, 0.3, face=[0.0, -1.0, 0.0]),
                           _person(2, 2.13, -0.37, face=[0.0, 1.0, 0.0])], P))
    out.append((_robot(), [_person(1, 2.0, 0.3, face=[1.0, -1.0, 0.0]),
                           _person(2, 2.13, -0.37, face=[0.0, 1.0, 0.0])], P))
    out.append((_robot(), [_person(1, 2.0, 0.3, face=[0.0, 1.0, 0.0]),
                           _person(2, 2.13, -0.37, face=[0.0, -1.0, 0.0])], P))
    # one person: CoMet's zone is Frozone's (the premise on the grown boundary)
    out.append((_robot(), [_person(1, 2.5, 0.8, 0.0, -0.4)], P))
    # nobody in the box, nobody at all near
    out.append((_robot(), [_person(1, -3.0, 0.0), _person(2, 9.0, 4.0)], P))
    # a robot away from the origin, turned, with a goal behind it; a long horizon
    out.append((_robot(40.0, -7.0, 2.5, 1.0, (30.0, -2.0)),
                [_person(1, 38.0, -5.5, 0.3, -0.9), _person(2, 38.4, -5.9, 0.3, -0.9),
                 _person(3, 37.0, -6.0)], P.with_(t_h=3.0)))
    # a wall of standing people across the path (CoMet falls back or is infeasible), on a
    # line and jittered
    out.append((_robot(), [_person(i + 1, 1.2, -2.0 + 0.45 * i) for i in range(10)],
                P.with_(t_h=2.0)))
    out.append((_robot(), [_person(i + 1, 1.2 + 0.013 * i + 0.001 * i * i,
                                   -1.93 + 0.43 * i + 0.007 * i * i) for i in range(10)],
                P.with_(t_h=2.0)))
    return out


def test_fast_verdicts_on_hostile_scenes_are_the_pipeline_s_or_uncertain():
    scenes = _hostile_scenes()
    batch = F.batch_of_scenes(scenes)
    v = F.check_scenes(batch)
    decided = 0
    for s, scene in enumerate(scenes):
        ref = _reference(*scene)
        if not v.uncertain[s]:
            decided += 1
            assert _agree(_mine(v, s), ref), (s, _mine(v, s), ref)
    # ties must be noticed: coincident people, gamma exactly, the threshold speed, the box,
    # the rule's angles, collinear hull points, linkage ties, equally near people
    assert v.uncertain[[0, 1, 2, 7, 8, 9, 11, 13, 21, 22, 27, 28, 30]].all()
    # generic scenes among them are decided fast: faces, one person, nobody in the box, a
    # robot away from the origin, the jittered wall
    assert not v.uncertain[[31, 33, 34, 35, 36, 38]].any()


def test_lattice_scenes_with_many_exact_ties():
    """People on a lattice with lattice velocities: exact distance ties, collinear hull
    points and symmetric scenes everywhere; what the fast path decides agrees."""
    rng = np.random.default_rng(5)
    scenes = []
    for _ in range(150):
        n = int(rng.integers(1, 9))
        cells = rng.choice(40, size=n, replace=False)
        people = []
        for k, cell in enumerate(cells):
            x, y = 1.0 + 0.5 * (cell % 8), -2.0 + 0.5 * (cell // 8)
            v = [(0.0, 0.0), (0.5, 0.0), (0.0, -0.5), (-0.5, 0.5)][int(rng.integers(0, 4))]
            people.append(_person(k + 1, x, y, *v))
        scenes.append((_robot(), people, CometParams().with_(t_h=float(rng.integers(1, 4)))))
    v = F.check_scenes(F.batch_of_scenes(scenes))
    for s, scene in enumerate(scenes):
        if not v.uncertain[s]:
            assert _agree(_mine(v, s), _reference(*scene)), s
    assert 0 < v.uncertain.sum() < len(scenes)


def test_chunks_and_jobs_do_not_change_the_result():
    one = list(F.check_random(4, 300, jobs=1, chunk=300))
    split = list(F.check_random(4, 300, jobs=2, chunk=70))
    assert [c.start for c in split] == [0, 70, 140, 210, 280]
    for name in ("premise", "le1", "lef", "phi_com", "phi_1", "phi_froz"):
        a = getattr(one[0], name)
        b = np.concatenate([getattr(c, name) for c in split])
        assert np.array_equal(a, b, equal_nan=True), name
    assert sorted(one[0].scenes) == sorted(c.start + s for c in split for s in c.scenes)


def test_prop1_command_fast_output_is_the_reference_output(capsys, tmp_path):
    args = ["prop1", "--random", "150", "--seed", "9"]
    assert main([*args, "--jobs", "1", "--out", str(tmp_path / "fast")]) == 0
    fast = capsys.readouterr()
    assert main([*args, "--reference", "--out", str(tmp_path / "ref")]) == 0
    ref = json.loads(capsys.readouterr().out)
    got = json.loads(fast.out)
    assert "150 random scenes" in fast.err
    assert got["counts"] == ref["counts"] and len(got["failures"]) == len(ref["failures"]) > 0
    for a, b in zip(got["failures"], ref["failures"], strict=True):
        fa, fb = Path(a.pop("saved")), Path(b.pop("saved"))
        assert (fa.parent.name, fa.name) == ("fast", fb.name) and fb.parent.name == "ref"
        assert a == b
    for f in (tmp_path / "ref").iterdir():           # the saved scenes are the same files
        assert (tmp_path / "fast" / f.name).read_text() == f.read_text()


def test_params_outside_the_compiled_path_are_refused_by_name():
    with pytest.raises(ValueError, match="params"):
        F.params_vector(CometParams(rule="heading"))
