"""Detectors (HOG, YOLO ONNX decoding), the face landmark model, sources and assets."""

from __future__ import annotations

import numpy as np
import pytest

from comet_opt.perception import assets
from comet_opt.perception.detection import HOGDetector, YoloOnnxDetector, decode_yolov8
from comet_opt.perception.sources import FolderSource, write_folder_frame
from comet_opt.perception.synthetic import SyntheticPerson, SyntheticScene


def _yolo_tensor(n_anchors=50, n_classes=3):
    out = np.zeros((1, 4 + n_classes, n_anchors), np.float32)
    out[0, :4, :] = [[320], [320], [10], [10]]
    out[0, 4:, :] = 0.01
    # two overlapping people and one car
    out[0, :4, 0] = [100, 200, 40, 120]
    out[0, 4, 0] = 0.9
    out[0, :4, 1] = [102, 202, 40, 120]
    out[0, 4, 1] = 0.8
    out[0, :4, 2] = [400, 300, 50, 50]
    out[0, 5, 2] = 0.95
    out[0, :4, 3] = [500, 250, 30, 90]
    out[0, 4, 3] = 0.6
    return out


def test_decode_yolov8_known_tensor():
    dets = decode_yolov8(_yolo_tensor(), scale=0.5, pad=(0.0, 80.0))
    assert len(dets) == 2                        # NMS merged the overlap, the car is dropped
    best = max(dets, key=lambda d: d.score)
    np.testing.assert_allclose(best.box, [(80 - 0) / 0.5, (140 - 80) / 0.5,
                                          (120 - 0) / 0.5, (260 - 80) / 0.5])
    assert best.score == pytest.approx(0.9)
    # the (N, 4 + C) layout decodes the same
    alt = decode_yolov8(_yolo_tensor()[0].T, scale=0.5, pad=(0.0, 80.0))
    assert sorted(d.score for d in alt) == sorted(d.score for d in dets)
    with pytest.raises(ValueError, match="yolo output"):
        decode_yolov8(np.zeros((3, 3)))


@pytest.fixture(scope="module")
def random_yolo(tmp_path_factory):
    """A randomly initialised conv net exported to ONNX with a YOLOv8-shaped output."""
    torch = pytest.importorskip("torch", reason="torch (extra [torch]) builds the test network")

    class TinyYolo(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.body = torch.nn.Sequential(
                torch.nn.Conv2d(3, 8, 3, stride=4, padding=1), torch.nn.ReLU(),
                torch.nn.Conv2d(8, 4 + 2, 3, stride=4, padding=1))

        def forward(self, x):
            y = self.body(x).flatten(2)                   # (1, 4 + C, anchors)
            boxes = torch.sigmoid(y[:, :4]) * 128.0
            return torch.cat([boxes, torch.sigmoid(y[:, 4:])], 1)

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("yolo") / "tiny.onnx"
    torch.onnx.export(TinyYolo().eval(), torch.rand(1, 3, 128, 128), str(path),
                      input_names=["images"], output_names=["output0"], opset_version=17,
                      dynamo=False)
    return path


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
def test_yolo_onnx_detector_runs_a_random_network(random_yolo, backend):
    det = YoloOnnxDetector(random_yolo, input_size=128, backend=backend, score_threshold=0.0)
    img = np.random.default_rng(0).integers(0, 255, (96, 160, 3), dtype=np.uint8)
    raw, r, left, top = det.raw(img)
    assert raw.shape == (1, 6, 64)
    assert r == pytest.approx(0.8) and top == pytest.approx((128 - 77) // 2)
    dets = det.detect(img)
    expected = decode_yolov8(raw, r, (left, top), score_threshold=0.0, image_size=(160, 96))
    assert len(dets) == len(expected) > 0
    for d in dets:
        assert 0 <= d.box[0] <= d.box[2] <= 160 and 0 <= d.box[1] <= d.box[3] <= 96


def test_both_yolo_backends_agree(random_yolo):
    img = np.random.default_rng(1).integers(0, 255, (128, 128, 3), dtype=np.uint8)
    a = YoloOnnxDetector(random_yolo, 128, "onnxruntime").raw(img)[0]
    b = YoloOnnxDetector(random_yolo, 128, "opencv").raw(img)[0]
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_yolo_missing_model_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.onnx"):
        YoloOnnxDetector(tmp_path / "missing.onnx")


def test_hog_detector_finds_nothing_in_an_empty_scene_and_returns_boxes():
    scene = SyntheticScene([SyntheticPerson(1, (3.0, 0.0))])
    frame, _ = scene.render(0.0)
    hog = HOGDetector(scale=1.2)
    dets = hog.detect(frame.color)
    for d in dets:
        assert d.box.shape == (4,) and d.box[2] > d.box[0] and d.box[3] > d.box[1]
    blank = np.full((480, 640, 3), 128, np.uint8)
    assert hog.detect(blank) == []


def test_face_landmark_model_runs_in_cv2_dnn():
    try:
        model = assets.path("face_landmark.tflite")
    except assets.AssetMissing as exc:
        pytest.fail(f"face model missing ({exc}); CI runs the fetch")
    from comet_opt.perception.faces import MediaPipeFaces

    faces = MediaPipeFaces(model)
    crop = np.random.default_rng(0).integers(0, 255, (120, 120, 3), dtype=np.uint8)
    pts, score = faces.landmarks(crop)
    assert pts.shape == (468, 3) and 0.0 <= score <= 1.0
    assert score < 0.5                            # noise is no face: C_i falls back to 0


def test_assets_missing_names_the_fetch_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COMET_OPT_ASSETS", str(tmp_path))
    with pytest.raises(assets.AssetMissing, match="assets fetch"):
        assets.path()
    assert assets.main(["path"]) == 1
    assert "fetch" in capsys.readouterr().err


def test_assets_extract_from_a_wheel(tmp_path):
    import zipfile

    wheel = tmp_path / "mediapipe-0.10.21-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as zf:
        for name, member in assets.ASSETS.items():
            zf.writestr(member, name.encode())
    files = assets.extract(wheel, tmp_path / "cache")
    assert sorted(f.name for f in files) == sorted(assets.ASSETS)
    # fetch is idempotent: everything present, nothing downloaded
    assert assets.fetch(tmp_path / "cache") == [tmp_path / "cache" / n for n in assets.ASSETS]


def test_folder_source_round_trip(tmp_path):
    scene = SyntheticScene([SyntheticPerson(1, (3.0, 0.5), (0.0, -0.5))],
                           robot_velocity=(0.2, 0.0))
    frames = [scene.render(k / 15.0)[0] for k in range(3)]
    for k, f in enumerate(frames):
        write_folder_frame(tmp_path, k, f)
    back = list(FolderSource(tmp_path))
    assert len(back) == 3
    for a, b in zip(frames, back, strict=True):
        np.testing.assert_array_equal(a.color, b.color)
        np.testing.assert_allclose(a.depth, b.depth, atol=6e-4)
        assert b.odometry.x == pytest.approx(a.odometry.x)
        assert b.timestamp == pytest.approx(a.timestamp)


def test_folder_source_without_intrinsics(tmp_path):
    with pytest.raises(ValueError, match="intrinsics.json"):
        FolderSource(tmp_path)
