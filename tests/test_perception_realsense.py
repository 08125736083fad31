"""RealSense recordings written through pyrealsense2's software device and replayed.

The synthetic renderer's frames (colour, depth in metres, intrinsics, timestamps) are pushed
through ``rs.software_device`` wrapped in ``rs.recorder`` (the SDK writes a rosbag2 ``.db3``),
then played back through :class:`RealSenseSource` (the SDK's playback device) and read through
:class:`RosbagSource` (``rosbags``). Tolerances: colour exact; depth within half a depth unit
(its quantisation); timestamps within 1 us (the SDK stores ms with 6 decimals); intrinsics
within float32 precision (the SDK stores them as float).
"""

from __future__ import annotations

import math
import sqlite3
import sys
import time

import cv2
import numpy as np
import pytest

from comet_opt.perception import Intrinsics, PerceptionPipeline
from comet_opt.perception.sources import (
    RealSenseError,
    RealSenseSource,
    RosbagSource,
    _TimestampPairing,
    is_realsense_recording,
    open_source,
    write_realsense_recording,
)
from comet_opt.perception.synthetic import (
    DepthNoise,
    SyntheticPerson,
    SyntheticScene,
    SyntheticSource,
)

rs = pytest.importorskip(
    "pyrealsense2",
    reason="pyrealsense2 (extra [realsense]) with Debian's libusb-1.0-0 is needed to write "
           "and play RealSense recordings; `make venv` installs both",
)


def _scene(**kw) -> SyntheticScene:
    return SyntheticScene([SyntheticPerson(1, (4.0, 1.0), (0.0, -0.6)),
                           SyntheticPerson(2, (5.0, -1.0))],
                          robot_velocity=(0.3, 0.0), **kw)


@pytest.fixture(scope="module")
def rendered():
    """Six 640x480 frames of a noisy scene (dropout, hole blobs, edge shadows) and the truth."""
    source = SyntheticSource(_scene(), fps=15.0, n_frames=6)
    return list(source), source.truths


@pytest.fixture(scope="module")
def recording(rendered, tmp_path_factory):
    path = tmp_path_factory.mktemp("rs") / "synthetic.db3"
    assert write_realsense_recording(path, rendered[0]) == 6
    return path


def _assert_round_trip(frames, ref, depth_units):
    assert len(frames) == len(ref)
    for got, want in zip(frames, ref, strict=True):
        np.testing.assert_array_equal(got.color, want.color)
        # holes stay holes, measurements stay within the quantisation step
        np.testing.assert_array_equal(got.depth > 0, want.depth > 0)
        assert np.abs(got.depth - want.depth).max() <= depth_units / 2 + 1e-6
        assert got.timestamp == pytest.approx(want.timestamp, abs=1e-6)
        for name in ("fx", "fy", "cx", "cy"):
            assert getattr(got.intrinsics, name) == pytest.approx(
                getattr(want.intrinsics, name), rel=1e-6)
        assert (got.intrinsics.width, got.intrinsics.height) == (640, 480)


def test_recording_plays_back_through_the_realsense_source(recording, rendered):
    frames = list(RealSenseSource(recording))
    _assert_round_trip(frames, rendered[0], 0.001)
    assert all(f.odometry is None for f in frames)


def test_recording_reads_through_the_rosbag2_source(recording, rendered):
    # timestamps come from the SDK's per-frame metadata (device time), not the write time
    _assert_round_trip(list(RosbagSource(recording)), rendered[0], 0.001)


def test_open_source_recognises_a_realsense_recording(recording, tmp_path):
    assert is_realsense_recording(recording)
    assert isinstance(open_source(str(recording)), RealSenseSource)
    assert not is_realsense_recording(tmp_path / "missing.db3")


def test_replayed_recording_locates_the_people(recording, rendered):
    truths = rendered[1]
    pipe = PerceptionPipeline()
    for frame, truth in zip(RealSenseSource(recording), truths, strict=True):
        out = pipe.step(frame, truth.detections())
    assert len(out.people) == 2
    for p in out.people:  # robot frame = world frame (a RealSense recording has no odometry)
        err = min(np.linalg.norm(p.position - t.robot_position) for t in truths[-1].people)
        assert err < 0.15


def test_compressed_recording_with_other_depth_units(rendered, tmp_path):
    path = tmp_path / "compressed.db3"
    frames = rendered[0][:4]
    units = 0.00025                      # an L515-like unit: the readers must use the recorded one
    write_realsense_recording(path, frames, depth_units=units, compress=True)
    with sqlite3.connect(path) as db:
        topics = {row[0] for row in db.execute("SELECT name FROM topics")}
    assert any(t.endswith("/image/data/compressedDepth") for t in topics)
    assert any(t.endswith("/image/data/compressed") for t in topics)
    _assert_round_trip(list(RealSenseSource(path)), frames, units)
    _assert_round_trip(list(RosbagSource(path)), frames, units)


def test_unregistered_depth_is_aligned_to_colour(tmp_path):
    # half-resolution depth, as on a real camera; noise-free so the truth is exact
    scene = _scene(noise=DepthNoise(0.0, 0.0, 0.0, 0, 0, 10.0))
    frames = list(SyntheticSource(scene, fps=15.0, n_frames=3))
    path = tmp_path / "decimated.db3"
    write_realsense_recording(path, frames, depth_decimation=2)
    played = list(RealSenseSource(path))
    assert len(played) == 3
    k = np.ones((3, 3), np.uint8)
    for got, want in zip(played, frames, strict=True):
        assert got.depth.shape == (480, 640)
        z, valid, have = want.depth, want.depth > 0, got.depth > 0
        # each aligned pixel holds a true depth from within one colour pixel of it
        zmax = cv2.dilate(z, k)
        zmin = cv2.erode(np.where(valid, z, np.inf).astype(np.float32), k)
        inside = (got.depth >= zmin - 1e-3) & (got.depth <= zmax + 1e-3)
        assert inside[have].mean() >= 0.999
        assert (valid & ~have).mean() <= 0.005
        assert (have & ~valid).mean() <= 0.005
    with pytest.raises(ValueError, match="not registered"):
        list(RosbagSource(path))


def test_slow_consumer_gets_every_frame_in_order(tmp_path):
    K = Intrinsics.from_fov(160, 120, math.radians(69.0))
    frames = list(SyntheticSource(_scene(intrinsics=K), fps=30.0, n_frames=40))
    path = tmp_path / "long.db3"
    write_realsense_recording(path, frames)
    played = []
    for frame in RealSenseSource(path, buffer=4):   # the playback outruns this consumer
        played.append(frame)
        time.sleep(0.004)
    assert [round(f.timestamp * 30) for f in played] == list(range(40))
    for got, want in zip(played, frames, strict=True):
        np.testing.assert_array_equal(got.color, want.color)
    assert len(list(RealSenseSource(path, n_frames=5))) == 5


def test_timestamp_pairing():
    pairing = _TimestampPairing(max_skew=0.02)
    out = []
    out += pairing.step("color", 0.000, "c0")   # waits for a depth frame at or after it
    out += pairing.step("depth", 0.004, "d0")
    out += pairing.step("depth", 0.034, "d1")
    out += pairing.step("color", 0.033, "c1")
    out += pairing.step("color", 0.100, "c2")   # no depth within 20 ms: dropped at the end
    out += pairing.step("depth", 0.070, "d2")
    out += pairing.flush()
    assert out == [("c0", "d0"), ("c1", "d1")]


def test_writer_rejects_bad_input(rendered, tmp_path):
    frames = rendered[0][:2]
    with pytest.raises(ValueError, match=r"\.db3"):
        write_realsense_recording(tmp_path / "x.bag", frames)
    with pytest.raises(ValueError, match="depth_units"):
        write_realsense_recording(tmp_path / "x.db3", frames, depth_units=0.0)
    with pytest.raises(ValueError, match="no frames"):
        write_realsense_recording(tmp_path / "x.db3", [])
    other = SyntheticSource(_scene(intrinsics=Intrinsics.from_fov(320, 240, 1.2)), n_frames=1)
    with pytest.raises(ValueError, match="intrinsics differ"):
        write_realsense_recording(tmp_path / "x.db3", [frames[0], *other])


def test_missing_recording_and_no_camera_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="not a file"):
        RealSenseSource(tmp_path / "none.db3")
    if len(rs.context().query_devices()) == 0:
        with pytest.raises(RealSenseError, match="no RealSense camera connected"):
            next(iter(RealSenseSource()))
    else:
        pytest.skip("a RealSense camera is connected: the no-camera error is not reachable")


def test_missing_driver_error_names_the_extra_and_libusb(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)   # import raises ImportError
    with pytest.raises(ImportError, match=r"comet-opt\[realsense\].*libusb-1\.0-0"):
        RealSenseSource()
