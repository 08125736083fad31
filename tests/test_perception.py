"""Perception pipeline on the synthetic RGB-D renderer: localisation, walking vectors,
tracking through occlusion, faces and the interaction condition (paper §IV-A)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from comet_opt.cli import main
from comet_opt.core.types import Face
from comet_opt.method.cohesion import interacting
from comet_opt.perception import (
    Intrinsics,
    LocalisationSettings,
    PerceptionPipeline,
    linear_fov_error,
    locate,
)
from comet_opt.perception.faces import head_pose, project_face_model
from comet_opt.perception.kalman import WalkingVectors
from comet_opt.perception.synthetic import (
    DepthNoise,
    OracleFaces,
    SyntheticPerson,
    SyntheticScene,
)
from comet_opt.perception.tracking import SortTracker


def test_localisation_with_noise_and_holes_is_within_10cm():
    people = [SyntheticPerson(i, (x, y)) for i, (x, y) in
              enumerate([(2.0, 0.0), (3.5, 1.2), (5.0, -1.5), (6.5, -2.8)], 1)]
    scene = SyntheticScene(people, noise=DepthNoise(dropout=0.2, hole_blobs=20), seed=3)
    frame, truth = scene.render(0.0)
    for p in truth.people:
        assert p.visible > 0.9
        loc = locate(p.box, frame.depth, frame.intrinsics, mount=scene.mount)
        assert loc is not None
        assert np.linalg.norm(loc.position - p.robot_position) < 0.10


def test_body_radius_and_range_corrections_matter():
    scene = SyntheticScene([SyntheticPerson(1, (3.0, 1.5))], noise=DepthNoise.none())
    frame, truth = scene.render(0.0)
    (p,) = truth.people
    exact = locate(p.box, frame.depth, frame.intrinsics)
    no_radius = locate(p.box, frame.depth, frame.intrinsics,
                       LocalisationSettings(body_radius=0.0))
    assert np.linalg.norm(exact.position - p.robot_position) < 0.03
    assert np.linalg.norm(no_radius.position - p.robot_position) > 0.15


def test_all_holes_give_no_position():
    scene = SyntheticScene([SyntheticPerson(1, (3.0, 0.0))], noise=DepthNoise.none())
    frame, truth = scene.render(0.0)
    depth = np.zeros_like(frame.depth)
    assert locate(truth.people[0].box, depth, frame.intrinsics) is None


def test_linear_fov_bearing_error_is_about_a_degree_or_two():
    K = Intrinsics.from_fov(640, 480, math.radians(69.0))
    err = math.degrees(linear_fov_error(K))
    assert 1.0 < err < 3.0
    scene = SyntheticScene([SyntheticPerson(1, (3.0, 1.6))], noise=DepthNoise.none())
    frame, truth = scene.render(0.0)
    (p,) = truth.people
    lin = locate(p.box, frame.depth, K, LocalisationSettings(bearing="linear_fov"))
    true_bearing = math.atan2(p.robot_position[1], p.robot_position[0])
    assert abs(lin.bearing - true_bearing) > math.radians(0.5)
    exact = locate(p.box, frame.depth, K)
    assert abs(exact.bearing - true_bearing) < abs(lin.bearing - true_bearing)


def test_walking_vectors_are_world_frame_while_the_robot_moves():
    people = [SyntheticPerson(1, (4.0, 1.5), (0.0, -0.7)), SyntheticPerson(2, (6.0, -1.0))]
    scene = SyntheticScene(people, robot_velocity=(0.4, 0.0), robot_yaw=0.0, seed=1)
    pipe = PerceptionPipeline()
    for k in range(30):
        frame, truth = scene.render(k / 15.0)
        out = pipe.step(frame, truth.detections())
    est = {p.id: p for p in out.people}
    assert len(est) == 2
    by_pos = {min(truth.people, key=lambda t: np.linalg.norm(t.position - p.position)).id: p
              for p in est.values()}
    assert np.linalg.norm(by_pos[1].velocity - [0.0, -0.7]) < 0.15
    assert np.linalg.norm(by_pos[2].velocity) < 0.15        # static, although the robot moves
    for pid, p in by_pos.items():
        true = next(t for t in truth.people if t.id == pid)
        assert np.linalg.norm(p.position - true.position) < 0.15


def test_walking_filter_state_shapes():
    wv = WalkingVectors()
    for k in range(5):
        (pos, vel), = wv.step(0.1 * k, {7: np.array([0.1 * k, 0.0])}).values()
        assert pos.shape == (2,) and vel.shape == (2,)
    assert vel[0] > 0.5


def test_tracking_keeps_ids_through_occlusion():
    # person 2 walks behind person 1 (further away), hidden for several frames
    people = [SyntheticPerson(1, (3.0, 0.0)), SyntheticPerson(2, (6.0, 1.5), (0.0, -1.0))]
    scene = SyntheticScene(people, noise=DepthNoise(), seed=2)
    tracker = SortTracker()
    ids_of_2, hidden = [], 0
    for k in range(45):
        frame, truth = scene.render(k / 15.0)
        dets = truth.detections(min_visible=0.5)
        hidden += len(dets) < 2
        tracks = tracker.step(dets)
        t2 = [tr for tr in tracks if abs(tr.box[0] - truth.people[1].box[0]) < 15
              and truth.people[1].visible >= 0.5]
        ids_of_2 += [t.id for t in t2]
    assert hidden >= 3, "scene must actually occlude person 2"
    assert len(set(ids_of_2)) == 1 and len(ids_of_2) > 25


def test_head_pose_recovers_a_known_orientation():
    K = Intrinsics.from_fov(640, 480, math.radians(69.0))
    yaw = math.radians(40.0)
    rvec = np.array([0.0, yaw, 0.0])
    tvec = np.array([0.2, -0.1, 1.5])
    pose = head_pose(project_face_model(rvec, tvec, K), K)
    expected = np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])
    assert np.degrees(np.arccos(np.clip(pose.direction @ expected, -1, 1))) < 1.0
    np.testing.assert_allclose(pose.position, tvec, atol=1e-3)


@pytest.mark.parametrize("yaw1, yaw2, expect", [
    (-math.pi / 2 - 0.3, math.pi / 2 + 0.3, True),     # facing each other
    (math.pi / 2 + 0.3, -math.pi / 2 - 0.3, False),    # turned away from each other
])
def test_interaction_condition_from_rendered_faces(yaw1, yaw2, expect):
    # person 1 on the left (+y) of person 2, 1.4 m apart, both turned partly to the camera.
    # (Eq. 7 with unit f_o needs the faces more than 1 m apart: squarely facing faces d apart
    # extrapolate to |d - 2|, which is below d only when d > 1.)
    people = [SyntheticPerson(1, (3.0, 0.7), face_yaw=yaw1),
              SyntheticPerson(2, (3.0, -0.7), face_yaw=yaw2)]
    scene = SyntheticScene(people, noise=DepthNoise(), seed=4)
    pipe = PerceptionPipeline()
    for k in range(3):
        frame, truth = scene.render(k / 15.0)
        out = pipe.step(frame, truth.detections(), faces=OracleFaces(truth, pixel_noise=0.3))
    faces = [p.face for p in out.people]
    assert all(isinstance(f, Face) for f in faces)
    for p, t in zip(sorted(out.people, key=lambda p: -p.position[1]), truth.people,
                    strict=True):
        assert np.degrees(np.arccos(np.clip(p.face.orientation @ t.face_world[1], -1, 1))) < 15
    assert interacting(faces[0], faces[1]) is expect
    (coh,) = out.cohesion
    assert coh.C_i > 0 if expect else coh.C_i < 0       # |theta_ij| = 0.6 rad < pi/4


def test_no_face_means_zero_interaction_term():
    people = [SyntheticPerson(1, (3.0, 0.4)), SyntheticPerson(2, (3.0, -0.4))]
    scene = SyntheticScene(people, seed=5)
    pipe = PerceptionPipeline()
    for k in range(3):
        frame, truth = scene.render(k / 15.0)
        out = pipe.step(frame, truth.detections())
    assert all(p.face is None for p in out.people)
    assert out.cohesion and out.cohesion[0].C_i == 0.0


def test_perceive_command_on_synthetic(tmp_path, capsys):
    code = main(["perceive", "synthetic:6", "--out", str(tmp_path), "--faces", "none"])
    assert code == 0
    frames = sorted(tmp_path.glob("frame_*.json"))
    assert len(frames) == 6 and len(list(tmp_path.glob("frame_*.png"))) == 6
    data = json.loads(frames[-1].read_text())
    assert {"timestamp", "people", "groups", "individuals"} <= data.keys()
    assert len(data["people"]) >= 4
    assert all(len(p["position"]) == 2 and len(p["velocity"]) == 2 for p in data["people"])


def test_perceive_bad_source_exits_2(tmp_path, capsys):
    assert main(["perceive", str(tmp_path / "nothing"), "--out", str(tmp_path)]) == 2
    assert "source" in capsys.readouterr().err
