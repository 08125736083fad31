"""Frame sources: a folder of images, a rosbag2 recording, a live or recorded RealSense.

Every source is an iterable of :class:`~comet_opt.perception.frames.RGBDFrame`; the synthetic
renderer (:class:`~comet_opt.perception.synthetic.SyntheticSource`) is one too.

Folder layout (:class:`FolderSource`)::

    intrinsics.json        {"width", "height", "fx", "fy", "cx", "cy", "depth_scale"?, "fps"?}
    color/000000.png ...   BGR images (any format OpenCV reads)
    depth/000000.png ...   16-bit depth in units of depth_scale (default 0.001 m) or .npy metres
    odometry.csv           optional: "index,timestamp,x,y,yaw" rows (header line allowed)

rosbag2 (:class:`RosbagSource`, read with ``rosbags``): ``sensor_msgs/msg/Image`` colour
(``bgr8``/``rgb8``) and depth (``16UC1`` mm or ``32FC1`` m, registered to colour),
``sensor_msgs/msg/CameraInfo`` and optionally ``nav_msgs/msg/Odometry``; the topics are given or
guessed from their names. Each colour image is paired with the nearest depth image in time
(within ``max_skew``) and the latest odometry.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from comet_opt.core.errors import InputError

from .frames import Intrinsics, Odometry, RGBDFrame

__all__ = ["FolderSource", "RosbagSource", "RealSenseSource", "RealSenseError", "open_source",
           "write_folder_frame", "write_realsense_recording", "is_realsense_recording"]


def _intrinsics(data: dict, where: str) -> Intrinsics:
    try:
        return Intrinsics(*(data[k] for k in ("width", "height", "fx", "fy", "cx", "cy")))
    except KeyError as exc:
        raise ValueError(f"{where}: missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{where}: bad intrinsics ({exc})") from None


class FolderSource:
    """Frames from a folder of colour and depth images (module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        meta_path = self.root / "intrinsics.json"
        if not meta_path.is_file():
            raise ValueError(f"{self.root}: no intrinsics.json (not an RGB-D folder)")
        from comet_opt.core.contracts import load_json

        meta = load_json(meta_path)
        if not isinstance(meta, dict):
            raise InputError(f"{meta_path}: expected an object")
        self.intrinsics = _intrinsics(meta, str(meta_path))
        try:
            self.depth_scale = float(meta.get("depth_scale", 0.001))
            self.fps = float(meta.get("fps", 15.0))
        except (TypeError, ValueError):
            raise InputError(f"{meta_path}: depth_scale and fps must be numbers") from None
        self.colors = sorted((self.root / "color").glob("*.*"))
        if not self.colors:
            raise ValueError(f"{self.root}/color: no images")
        self.odometry: dict[str, tuple[float, Odometry]] = {}
        odo = self.root / "odometry.csv"
        if odo.is_file():
            for n, line in enumerate(odo.read_text().splitlines(), start=1):
                parts = [p.strip() for p in line.split(",")]
                if not parts[0] or not parts[0].lstrip("-").isdigit():
                    continue
                if len(parts) != 5:
                    raise ValueError(f"{odo}:{n}: expected index,timestamp,x,y,yaw")
                i, t, x, y, yaw = parts
                self.odometry[f"{int(i):06d}"] = (float(t), Odometry(float(x), float(y),
                                                                     float(yaw)))

    def __iter__(self) -> Iterator[RGBDFrame]:
        for k, cpath in enumerate(self.colors):
            stem = cpath.stem
            color = cv2.imread(str(cpath), cv2.IMREAD_COLOR)
            if color is None:
                raise ValueError(f"{cpath}: cannot read image")
            npy = self.root / "depth" / f"{stem}.npy"
            if npy.is_file():
                depth = np.load(npy).astype(np.float32)
            else:
                dpath = self.root / "depth" / f"{stem}.png"
                raw = cv2.imread(str(dpath), cv2.IMREAD_UNCHANGED)
                if raw is None:
                    raise ValueError(f"{dpath}: missing or unreadable depth image")
                depth = raw.astype(np.float32) * self.depth_scale
            t, odo = self.odometry.get(stem, (k / self.fps, None))
            yield RGBDFrame(color, depth, self.intrinsics, t, odo)


def write_folder_frame(root: str | Path, index: int, frame: RGBDFrame,
                       depth_scale: float = 0.001) -> None:
    """Write one frame in the :class:`FolderSource` layout (intrinsics written once)."""
    root = Path(root)
    (root / "color").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(parents=True, exist_ok=True)
    meta = root / "intrinsics.json"
    if not meta.exists():
        meta.write_text(json.dumps({**frame.intrinsics.to_json(), "depth_scale": depth_scale}))
    cv2.imwrite(str(root / "color" / f"{index:06d}.png"), frame.color)
    mm = np.clip(np.round(frame.depth / depth_scale), 0, 65535).astype(np.uint16)
    cv2.imwrite(str(root / "depth" / f"{index:06d}.png"), mm)
    if frame.odometry is not None:
        o = frame.odometry
        with open(root / "odometry.csv", "a") as fh:
            fh.write(f"{index},{frame.timestamp},{o.x},{o.y},{o.yaw}\n")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


_IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")


def _image(msg, depth_units: float = 1e-3) -> np.ndarray:
    """A ``sensor_msgs`` Image or CompressedImage as BGR ``uint8`` or depth in metres.

    16-bit depth (``16UC1``/``mono16``, or ROS ``compressedDepth`` PNG) is in units of
    ``depth_units`` m; ``32FC1`` is metres. A compressed colour image (PNG/JPEG) decodes to BGR
    (``image_transport``'s convention).
    """
    if hasattr(msg, "format"):                       # sensor_msgs/msg/CompressedImage
        fmt, data = msg.format.lower(), np.frombuffer(bytes(msg.data), np.uint8)
        if "compresseddepth" in fmt:
            # compressed_depth_image_transport: 12-byte config header, then a 16-bit PNG
            raw = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED)
            if raw is None or raw.dtype != np.uint16:
                raise ValueError(f"rosbag image: cannot decode depth {msg.format!r}")
            return raw.astype(np.float32) * np.float32(depth_units)
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"rosbag image: cannot decode {msg.format!r}")
        return img
    enc = msg.encoding.lower()
    data = np.frombuffer(bytes(msg.data), dtype={"16uc1": np.uint16, "mono16": np.uint16,
                                                 "32fc1": np.float32}.get(enc, np.uint8))
    if enc in ("bgr8", "rgb8"):
        img = data.reshape(msg.height, msg.step // 3 if msg.step else msg.width, 3)
        img = img[:, :msg.width]
        return img[:, :, ::-1].copy() if enc == "rgb8" else img.copy()
    if enc in ("16uc1", "mono16"):
        raw = data.reshape(msg.height, -1)[:, :msg.width]
        return raw.astype(np.float32) * np.float32(depth_units)
    if enc == "32fc1":
        return data.reshape(msg.height, -1)[:, :msg.width].astype(np.float32)
    raise ValueError(f"rosbag image: unsupported encoding {msg.encoding!r}")


def _realsense_base(topic: str) -> str | None:
    """``/device_0/sensor_0/Depth_0`` for a RealSense recording's image topic, else None."""
    if topic.startswith("/device_") and "/image/" in topic:
        return topic.split("/image/", 1)[0]
    return None


def _realsense_metadata(text: str) -> dict[str, str]:
    """``key=value;key=value`` of a RealSense recording's ``.../image/metadata`` message."""
    return dict(item.split("=", 1) for item in text.split(";") if "=" in item)


def _info_topic_of(image_topic: str, infos: list[str]) -> str | None:
    """The CameraInfo topic beside an image topic (``.../image/camera_info`` in a RealSense
    recording, ``<parent>/camera_info`` in a ROS driver's)."""
    base = _realsense_base(image_topic)
    candidates = ([f"{base}/image/camera_info"] if base else [])
    candidates.append(image_topic.rsplit("/", 1)[0] + "/camera_info")
    return next((t for t in candidates if t in infos), None)


class RosbagSource:
    """Frames from a rosbag2 recording (``.db3`` or ``.mcap`` folder or file), read with
    ``rosbags``.

    Also reads the RealSense SDK's own recordings (rosbag2 ``.db3`` with topics
    ``/device_0/sensor_<i>/<Stream>_0/image/data[/compressed|/compressedDepth]``, no type
    definitions: the ROS 2 Humble types are assumed): the frame timestamps and depth units then
    come from each image's ``.../image/metadata`` message (the device timestamp, not the
    writing time in the header). Depth must be registered to colour; a RealSense recording
    whose depth stream has other intrinsics than colour is refused (play it with
    :class:`RealSenseSource`, which aligns).
    """

    def __init__(self, path: str | Path, color_topic: str | None = None,
                 depth_topic: str | None = None, info_topic: str | None = None,
                 odom_topic: str | None = None, max_skew: float = 0.05) -> None:
        self.path = Path(path)
        self.topics = {"color": color_topic, "depth": depth_topic, "info": info_topic,
                       "odom": odom_topic}
        self.max_skew = float(max_skew)

    def _guess(self, connections) -> dict[str, str | None]:
        topics = dict(self.topics)
        by_type: dict[str, list[str]] = {}
        for c in connections:
            by_type.setdefault(c.msgtype, []).append(c.topic)
        images = [t for typ in _IMAGE_TYPES for t in by_type.get(typ, [])]
        if topics["color"] is None:
            topics["color"] = next((t for t in images if ("color" in t.lower()
                                                          or "rgb" in t.lower())
                                    and "depth" not in t.lower()), None)
        if topics["depth"] is None:
            topics["depth"] = next((t for t in images if "depth" in t.lower()), None)
        infos = by_type.get("sensor_msgs/msg/CameraInfo", [])
        if topics["info"] is None and topics["color"] is not None:
            topics["info"] = _info_topic_of(topics["color"], infos)
        if topics["info"] is None:
            topics["info"] = next((t for t in infos if ("color" in t.lower()
                                                        or "rgb" in t.lower())
                                   and "depth" not in t.lower()), infos[0] if infos else None)
        if topics["odom"] is None:
            odoms = by_type.get("nav_msgs/msg/Odometry", [])
            topics["odom"] = odoms[0] if odoms else None
        for key in ("color", "depth", "info"):
            if topics[key] is None:
                raise ValueError(f"{self.path}: no {key} topic found (pass {key}_topic)")
        depth_info = _info_topic_of(topics["depth"], infos)
        topics["depth_info"] = depth_info if depth_info != topics["info"] else None
        for key in ("color", "depth"):
            base = _realsense_base(topics[key])
            topics[f"{key}_meta"] = f"{base}/image/metadata" if base else None
        return topics

    def __iter__(self) -> Iterator[RGBDFrame]:
        import sqlite3
        import struct

        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2 import ReaderError
        from rosbags.typesys import Stores, get_typestore

        try:
            yield from self._read(AnyReader, get_typestore(Stores.ROS2_HUMBLE))
        except (AnyReaderError, ReaderError, sqlite3.Error, KeyError, IndexError,
                AttributeError, struct.error, UnicodeDecodeError) as exc:
            # a damaged or foreign file: rosbags' own errors, or a message that does not
            # deserialise as the type its connection claims
            lines = str(exc).strip().splitlines()
            raise InputError(f"{self.path}: not a readable rosbag2 recording "
                             f"({type(exc).__name__}: {lines[0][:200] if lines else ''})"
                             ) from None

    def _read(self, AnyReader, typestore) -> Iterator[RGBDFrame]:
        with AnyReader([self.path], default_typestore=typestore) as reader:
            topics = self._guess(reader.connections)
            wanted = [c for c in reader.connections if c.topic in topics.values()]
            raw_images: dict[str, list] = {"color": [], "depth": []}
            meta: dict[tuple[str, int], dict[str, str]] = {}
            odoms = []
            K: Intrinsics | None = None
            K_depth: Intrinsics | None = None
            for conn, logtime, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic in (topics["info"], topics["depth_info"]):
                    k = np.asarray(msg.k, float)
                    info = Intrinsics(msg.width, msg.height, k[0], k[4], k[2], k[5])
                    if conn.topic == topics["info"] and K is None:
                        K = info
                    elif conn.topic == topics["depth_info"] and K_depth is None:
                        K_depth = info
                elif conn.topic == topics["color"]:
                    raw_images["color"].append((logtime, _stamp(msg), msg))
                elif conn.topic == topics["depth"]:
                    raw_images["depth"].append((logtime, _stamp(msg), msg))
                elif conn.topic in (topics["color_meta"], topics["depth_meta"]):
                    key = "color" if conn.topic == topics["color_meta"] else "depth"
                    meta[(key, logtime)] = _realsense_metadata(msg.data)
                elif conn.topic == topics["odom"]:
                    q = msg.pose.pose.orientation
                    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
                    p = msg.pose.pose.position
                    odoms.append((_stamp(msg), Odometry(p.x, p.y, yaw)))
        if K is None:
            raise ValueError(f"{self.path}: no CameraInfo message on {topics['info']}")
        if K_depth is not None and topics["depth_meta"] and not np.allclose(
                [K_depth.width, K_depth.height, K_depth.fx, K_depth.fy, K_depth.cx, K_depth.cy],
                [K.width, K.height, K.fx, K.fy, K.cx, K.cy], rtol=1e-6, atol=1e-6):
            raise ValueError(f"{self.path}: depth ({topics['depth']}) is not registered to "
                             "colour (other intrinsics); play this RealSense recording with "
                             "RealSenseSource, which aligns depth to colour")

        def decoded(key: str):
            out = []
            for logtime, stamp, msg in raw_images[key]:
                m = meta.get((key, logtime))
                if m is not None and "timestamp" in m:
                    stamp = float(m["timestamp"]) * 1e-3        # device time, ms
                units = float(m.get("depth_units", 1e-3)) if m is not None else 1e-3
                out.append((stamp, msg, units))
            out.sort(key=lambda item: item[0])
            return out

        colors, depths = decoded("color"), decoded("depth")
        dt = np.array([t for t, _, _ in depths])
        odoms.sort(key=lambda item: item[0])
        ot = np.array([t for t, _ in odoms])
        for t, cmsg, _ in colors:
            if not dt.size:
                break
            j = int(np.argmin(np.abs(dt - t)))
            if abs(dt[j] - t) > self.max_skew:
                continue
            odo = None
            if ot.size:
                i = int(np.searchsorted(ot, t + 1e-9)) - 1
                odo = odoms[max(i, 0)][1]
            _, dmsg, units = depths[j]
            yield RGBDFrame(_image(cmsg), _image(dmsg, units), K, t, odo)


class RealSenseError(RuntimeError):
    """A RealSense camera or recording cannot be used (no camera, unreadable recording...)."""


def _import_realsense():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise ImportError(
            "RealSense source needs pyrealsense2: pip install 'comet-opt[realsense]' "
            f"(it also needs the system library libusb-1.0-0); import failed: {exc}"
        ) from None
    return rs


def _rs_intrinsics(intr) -> Intrinsics:
    return Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)


def _rs_color(frame, rs) -> np.ndarray:
    """A RealSense colour frame as a BGR ``uint8`` image (``bgr8``, ``rgb8``, ``bgra8``,
    ``rgba8``, ``yuyv``)."""
    fmt = frame.profile.format()
    data = np.asanyarray(frame.get_data())
    if fmt == rs.format.bgr8:
        return data.copy()
    if fmt == rs.format.rgb8:
        return data[:, :, ::-1].copy()
    if fmt == rs.format.bgra8:
        return data[:, :, :3].copy()
    if fmt == rs.format.rgba8:
        return data[:, :, 2::-1].copy()
    if fmt == rs.format.yuyv:
        return cv2.cvtColor(data.reshape(frame.get_height(), frame.get_width(), 2),
                            cv2.COLOR_YUV2BGR_YUYV)
    raise RealSenseError(f"RealSense colour stream: unsupported format {fmt}")


class _TimestampPairing:
    """Pairs each colour frame with the depth frame nearest in time (within ``max_skew`` s).

    ``step(kind, t, item)`` takes frames in arrival order (``kind`` ``"color"`` or ``"depth"``)
    and returns the ``(color, depth)`` pairs it can decide now: a colour frame is decided once a
    depth frame at or after it has arrived (the nearest one is then known), or at ``flush()``.
    Colour frames with no depth within ``max_skew`` are dropped.
    """

    def __init__(self, max_skew: float, keep: int = 4) -> None:
        self.max_skew = max_skew
        self.keep = keep
        self.colors: list[tuple[float, object]] = []
        self.depths: list[tuple[float, object]] = []

    def _decide(self, final: bool) -> list[tuple[object, object]]:
        pairs = []
        while self.colors:
            t, color = self.colors[0]
            if not final and not (self.depths and self.depths[-1][0] >= t):
                break
            self.colors.pop(0)
            if self.depths:
                j = int(np.argmin([abs(td - t) for td, _ in self.depths]))
                if abs(self.depths[j][0] - t) <= self.max_skew:
                    pairs.append((color, self.depths[j][1]))
        # older depth frames can no longer be the nearest to a later colour frame
        del self.depths[:-self.keep]
        return pairs

    def step(self, kind: str, t: float, item) -> list[tuple[object, object]]:
        (self.colors if kind == "color" else self.depths).append((t, item))
        return self._decide(final=False)

    def flush(self) -> list[tuple[object, object]]:
        return self._decide(final=True)


class RealSenseSource:
    """A live Intel RealSense camera, or a RealSense recording, via ``pyrealsense2``.

    Live (``recording=None``): ``rs.pipeline`` with colour ``bgr8`` and depth ``z16`` at
    ``width x height`` and ``fps``; :class:`RealSenseError` if no camera is connected.

    Recording (``.db3``, rosbag2, as written by pyrealsense2 >= 2.56 and by
    :func:`write_realsense_recording`; older SDKs wrote ROS1 ``.bag``): played back through the
    SDK's playback device in non-real-time mode, so no frame is dropped however slow the
    consumer (the playback is paused while more than ``buffer`` frames wait; a playback that
    delivers nothing for ``stall_timeout`` s raises :class:`RealSenseError`). Each colour frame
    is paired with the depth frame nearest in time (within ``max_skew`` s, default half a frame
    period). If the depth stream is not already registered to colour (other intrinsics or a
    non-identity extrinsic), it is aligned to colour with ``rs.align``; registered depth is
    passed through untouched (aligning it again would dilate depth edges by a pixel).

    Frames: BGR colour, depth in metres (each depth frame's own depth units), the colour
    stream's intrinsics, and the colour frame's device timestamp (ms in the SDK) in seconds.
    No odometry (a RealSense recording has none). Needs the optional extra ``[realsense]``
    (``pyrealsense2``, which needs Debian's ``libusb-1.0-0``).
    """

    def __init__(self, recording: str | Path | None = None, width: int = 640, height: int = 480,
                 fps: int = 15, n_frames: int | None = None, max_skew: float | None = None,
                 buffer: int = 8, stall_timeout: float = 10.0) -> None:
        self.rs = _import_realsense()
        if recording is not None:
            recording = Path(recording)
            if not recording.is_file():
                raise ValueError(f"realsense recording: {recording} is not a file")
        if n_frames is not None and n_frames < 0:
            raise ValueError(f"realsense.n_frames: must be >= 0, got {n_frames}")
        if max_skew is not None and not max_skew >= 0:
            raise ValueError(f"realsense.max_skew: must be >= 0, got {max_skew}")
        if buffer < 1:
            raise ValueError(f"realsense.buffer: must be >= 1, got {buffer}")
        self.recording, self.size, self.fps = recording, (width, height), fps
        if not stall_timeout > 0:
            raise ValueError(f"realsense.stall_timeout: must be > 0, got {stall_timeout}")
        self.n_frames, self.max_skew, self.buffer = n_frames, max_skew, int(buffer)
        self.stall_timeout = float(stall_timeout)

    def __iter__(self) -> Iterator[RGBDFrame]:
        frames = self._live() if self.recording is None else self._playback()
        for k, frame in enumerate(frames):
            if self.n_frames is not None and k >= self.n_frames:
                break
            yield frame

    def _live(self) -> Iterator[RGBDFrame]:
        rs = self.rs
        if len(rs.context().query_devices()) == 0:
            raise RealSenseError("realsense: no RealSense camera connected (for a recording "
                                 "pass its path: RealSenseSource('rec.db3'))")
        pipe, cfg = rs.pipeline(), rs.config()
        w, h = self.size
        cfg.enable_stream(rs.stream.color, w, h, rs.format.bgr8, self.fps)
        cfg.enable_stream(rs.stream.depth, w, h, rs.format.z16, self.fps)
        try:
            profile = pipe.start(cfg)
        except RuntimeError as exc:
            raise RealSenseError(f"realsense: cannot start the camera at {w}x{h} "
                                 f"{self.fps} fps: {exc}") from None
        scale = profile.get_device().first_depth_sensor().get_depth_scale()
        align = rs.align(rs.stream.color)
        try:
            while True:
                ok, frames = pipe.try_wait_for_frames(1000)
                if not ok:
                    break
                frames = align.process(frames)
                c, d = frames.get_color_frame(), frames.get_depth_frame()
                if not c or not d:
                    continue
                K = _rs_intrinsics(c.profile.as_video_stream_profile().intrinsics)
                color = np.asanyarray(c.get_data()).copy()
                depth = np.asanyarray(d.get_data()).astype(np.float32) * scale
                yield RGBDFrame(color, depth, K, c.get_timestamp() * 1e-3)
        finally:
            pipe.stop()

    def _playback(self) -> Iterator[RGBDFrame]:
        import collections
        import threading
        import time

        rs = self.rs
        try:
            device = rs.context().load_device(str(self.recording))
        except RuntimeError as exc:
            raise RealSenseError(f"realsense recording {self.recording}: {exc}") from None
        playback = device.as_playback()
        playback.set_real_time(False)
        depth_profile = color_profile = None
        opened = []
        for sensor in playback.query_sensors():
            wanted = []
            for p in sensor.get_stream_profiles():
                if p.stream_type() == rs.stream.depth and depth_profile is None:
                    depth_profile = p.as_video_stream_profile()
                    wanted.append(p)
                elif p.stream_type() == rs.stream.color and color_profile is None:
                    color_profile = p.as_video_stream_profile()
                    wanted.append(p)
            if wanted:
                opened.append((sensor, wanted))
        if depth_profile is None or color_profile is None:
            missing = "depth" if depth_profile is None else "colour"
            raise RealSenseError(f"realsense recording {self.recording}: no {missing} stream")
        K = _rs_intrinsics(color_profile.get_intrinsics())
        registered = self._registered(depth_profile, color_profile)
        max_skew = (0.5 / max(color_profile.fps(), 1) if self.max_skew is None
                    else self.max_skew)

        # Frames arrive on the SDK's threads; they are kept (frame.keep) in `arrived` and the
        # playback is paused while more than `buffer` wait (no frame is dropped).
        arrived: collections.deque = collections.deque()
        lock, event = threading.Lock(), threading.Event()

        def on_frame(frame) -> None:
            frame.keep()
            with lock:
                arrived.append(frame)
            event.set()

        pairing = _TimestampPairing(max_skew)
        to_frame = self._converter(registered)
        started, paused = [], False
        try:
            # the playback starts with the first sensor: hold it until every sensor listens
            playback.pause()
            paused = True
            for sensor, wanted in opened:
                sensor.open(wanted)
                sensor.start(on_frame)
                started.append(sensor)
            ended = False
            last = time.monotonic()
            while True:
                with lock:
                    frame = arrived.popleft() if arrived else None
                    waiting = len(arrived)
                if frame is None:
                    if ended:
                        break
                    if paused:
                        playback.resume()
                        paused = False
                    if time.monotonic() - last > self.stall_timeout:
                        raise RealSenseError(
                            f"realsense recording {self.recording}: no frame for "
                            f"{self.stall_timeout} s while playing")
                    event.wait(0.05)
                    event.clear()
                    if playback.current_status() == rs.playback_status.stopped:
                        # stopping the sensors delivers any frame still in the SDK's queues
                        for sensor in started:
                            sensor.stop()
                        started.clear()
                        ended = True
                    continue
                if waiting > self.buffer and not paused:
                    playback.pause()
                    paused = True
                elif waiting < self.buffer // 2 and paused:
                    playback.resume()
                    paused = False
                last = time.monotonic()
                kind = "depth" if frame.profile.stream_type() == rs.stream.depth else "color"
                for c, d in pairing.step(kind, frame.get_timestamp() * 1e-3, frame):
                    yield to_frame(c, d, K)
            for c, d in pairing.flush():
                yield to_frame(c, d, K)
        finally:
            if paused:
                playback.resume()
            for sensor in started:
                sensor.stop()
            for sensor, _ in opened:
                sensor.close()

    @staticmethod
    def _registered(depth_profile, color_profile) -> bool:
        """Depth already registered to colour: same intrinsics, identity extrinsic."""
        di, ci = depth_profile.get_intrinsics(), color_profile.get_intrinsics()
        same = ((di.width, di.height) == (ci.width, ci.height)
                and np.allclose([di.fx, di.fy, di.ppx, di.ppy], [ci.fx, ci.fy, ci.ppx, ci.ppy],
                                atol=1e-6)
                and np.allclose(di.coeffs, ci.coeffs, atol=1e-9))
        if not same:
            return False
        try:
            e = depth_profile.get_extrinsics_to(color_profile)
        except RuntimeError:
            return True  # no extrinsic recorded: a single registered stream pair
        return bool(np.allclose(e.rotation, np.eye(3).reshape(-1), atol=1e-9)
                    and np.allclose(e.translation, 0.0, atol=1e-9))

    def _converter(self, registered: bool):
        """``(color_frame, depth_frame, K) -> RGBDFrame``, aligning depth to colour if needed."""
        rs = self.rs
        if registered:
            def convert(c, d, K: Intrinsics) -> RGBDFrame:
                d = d.as_depth_frame()
                depth = np.asanyarray(d.get_data()).astype(np.float32) * d.get_units()
                return RGBDFrame(_rs_color(c, rs), depth, K, c.get_timestamp() * 1e-3)
            return convert

        # rs.align takes a frameset: compose one from the chosen pair.
        composed = rs.frame_queue(2, keep_frames=True)
        pair: dict[str, object] = {}

        def compose(_frame, source) -> None:
            source.frame_ready(source.allocate_composite_frame([pair["depth"], pair["color"]]))

        composer = rs.processing_block(compose)
        composer.start(composed)
        align = rs.align(rs.stream.color)

        def convert_aligned(c, d, K: Intrinsics) -> RGBDFrame:
            pair["depth"], pair["color"] = d, c
            composer.invoke(d)
            ok, frameset = composed.try_wait_for_frame(5000)
            if not ok:
                raise RealSenseError("realsense: composing a depth/colour frameset timed out")
            aligned = align.process(frameset.as_frameset()).get_depth_frame()
            depth = np.asanyarray(aligned.get_data()).astype(np.float32) * aligned.get_units()
            return RGBDFrame(_rs_color(c, rs), depth, K, c.get_timestamp() * 1e-3)
        return convert_aligned


def write_realsense_recording(path: str | Path, frames, depth_units: float = 0.001,
                              compress: bool = False, realtime: bool = False,
                              depth_decimation: int = 1,
                              name: str = "comet-opt software camera") -> int:
    """Record RGB-D frames as a RealSense recording through pyrealsense2's software device.

    A ``rs.software_device`` with a depth sensor (``z16`` in units of ``depth_units`` m, the
    ``depth_units`` option recorded) and a colour sensor (``bgr8``), both with the first
    frame's intrinsics (no distortion) and an identity extrinsic, is wrapped in ``rs.recorder``;
    each frame is pushed with its timestamp (ms, hardware clock) and frame number. The SDK
    writes a rosbag2 ``.db3`` file (its RealSense layout: ``/device_0/sensor_0/Depth_0/...``)
    that :class:`RealSenseSource` and :class:`RosbagSource` read back.

    Parameters
    ----------
    path : str or Path
        Output file; must end in ``.db3`` (the SDK refuses anything else). Overwritten.
    frames : iterable of RGBDFrame
        All with the same intrinsics (of the first frame).
    depth_units : float
        Metres per depth count; depth is rounded to it (error <= depth_units / 2) and
        clipped at ``65535 * depth_units``.
    compress : bool
        The SDK's lossless PNG compression of both streams. Its writer drops frames it
        cannot compress in time, so pushing is paced (as ``realtime``) when compressing.
    realtime : bool
        Push at the frames' own rate (the recording's log times then follow them).
    depth_decimation : int
        Keep every n-th depth pixel (intrinsics scaled to match) so that depth and colour
        differ in resolution, as on a real camera, and playback must align them.
    name : str
        The device name recorded.

    Returns the number of frames written. Raises :class:`RealSenseError` if the recording does
    not hold every frame on both streams (the SDK's writer dropped some).
    """
    import time

    rs = _import_realsense()
    path, n_dec = _check_recording_args(path, depth_units, depth_decimation)
    if path.exists():
        path.unlink()
    pace = realtime or compress
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise ValueError("realsense recording: no frames")
    K = first.intrinsics
    dev, streams = _software_camera(rs, K, depth_units, n_dec, name)
    recorder = rs.recorder(str(path), dev, bool(compress))
    sensors = recorder.query_sensors()
    for sensor in sensors:
        sensor.open(sensor.get_stream_profiles()[0])
        sensor.start(lambda _frame: None)
    n = 0
    t_wall = t_frame = None
    try:
        for n, frame in enumerate(itertools.chain([first], it)):
            if frame.intrinsics != K:
                raise ValueError(f"realsense recording: frame {n} intrinsics differ from the "
                                 "first frame's")
            if pace:
                if t_wall is None:
                    t_wall, t_frame = time.perf_counter(), frame.timestamp
                delay = (frame.timestamp - t_frame) - (time.perf_counter() - t_wall)
                time.sleep(max(delay, 0.0))
            _push_frame(rs, streams, frame, n, depth_units, n_dec)
        n += 1
    finally:
        for sensor in sensors:
            sensor.stop()
            sensor.close()
        # the file is finished when the last reference to the recorder (its sensors) goes
        del sensor, sensors, recorder, streams, dev
    written = _recorded_image_counts(path)
    if len(written) != 2 or any(count != n for count in written.values()):
        raise RealSenseError(f"realsense recording {path}: the SDK wrote {written} of {n} "
                             "frames per stream (pace the writer: realtime=True)")
    return n


def _check_recording_args(path, depth_units: float, depth_decimation: int
                          ) -> tuple[Path, int]:
    """The output path (``.db3``) and the depth decimation, validated."""
    path = Path(path)
    if path.suffix != ".db3":
        raise ValueError(f"realsense recording: {path} must end in .db3")
    if not (depth_units > 0 and math.isfinite(depth_units)):
        raise ValueError(f"depth_units: must be > 0, got {depth_units}")
    if int(depth_decimation) != depth_decimation or depth_decimation < 1:
        raise ValueError(f"depth_decimation: must be a positive integer, got {depth_decimation}")
    return path, int(depth_decimation)


def _video_stream(rs, kind, uid, fmt, bpp, w, h, fx, fy, cx, cy, fps):
    """An ``rs.video_stream`` with pinhole intrinsics and no distortion."""
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, fx, fy, cx, cy
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height = kind, 0, uid, w, h
    vs.fps, vs.bpp, vs.fmt, vs.intrinsics = fps, bpp, fmt, intr
    return vs


def _software_camera(rs, K, depth_units: float, n_dec: int, name: str):
    """A ``rs.software_device`` with a depth (``z16``, ``depth_units``) and a colour
    (``bgr8``) sensor of intrinsics ``K`` (depth decimated by ``n_dec``) and an identity
    extrinsic. Returns the device and ``((sensor, profile, bytes per pixel), ...)`` for depth
    and colour."""
    dev = rs.software_device()
    dev.register_info(rs.camera_info.name, name)
    dev.register_info(rs.camera_info.serial_number, "0")
    depth_sensor, color_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")
    depth_sensor.add_read_only_option(rs.option.depth_units, float(depth_units))
    fps = 30  # nominal stream rate; the frames' timestamps are what is replayed
    dw, dh = -(-K.width // n_dec), -(-K.height // n_dec)
    depth_profile = depth_sensor.add_video_stream(_video_stream(
        rs, rs.stream.depth, 0, rs.format.z16, 2, dw, dh, K.fx / n_dec, K.fy / n_dec,
        K.cx / n_dec, K.cy / n_dec, fps)).as_video_stream_profile()
    color_profile = color_sensor.add_video_stream(_video_stream(
        rs, rs.stream.color, 1, rs.format.bgr8, 3, K.width, K.height, K.fx, K.fy, K.cx, K.cy,
        fps)).as_video_stream_profile()
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0] * 3
    depth_profile.register_extrinsics_to(color_profile, identity)
    return dev, ((depth_sensor, depth_profile, 2), (color_sensor, color_profile, 3))


def _push_frame(rs, streams, frame, n: int, depth_units: float, n_dec: int) -> None:
    """Push frame ``n`` to both software sensors (timestamp in ms, hardware clock)."""
    counts = np.clip(np.round(frame.depth[::n_dec, ::n_dec] / depth_units), 0, 65535)
    pixels_of = {2: counts.astype(np.uint16), 3: np.ascontiguousarray(frame.color)}
    for sensor, profile, bpp in streams:
        pixels = pixels_of[bpp]
        sw = rs.software_video_frame()
        sw.pixels, sw.bpp, sw.stride = pixels, bpp, pixels.shape[1] * bpp
        sw.timestamp = frame.timestamp * 1e3
        sw.domain = rs.timestamp_domain.hardware_clock
        sw.frame_number, sw.profile = n, profile
        if bpp == 2:
            sw.depth_units = float(depth_units)
        sensor.on_video_frame(sw)


def _recorded_image_counts(path: Path) -> dict[str, int]:
    """Image messages per topic in a finished ``.db3`` recording."""
    import sqlite3

    with sqlite3.connect(path) as db:
        rows = db.execute("SELECT t.name, COUNT(*) FROM messages m JOIN topics t "
                          "ON t.id = m.topic_id WHERE t.name LIKE '%/image/data%' "
                          "GROUP BY t.name").fetchall()
    return {name: count for name, count in rows}


def is_realsense_recording(path: str | Path) -> bool:
    """Whether ``path`` is a ``.db3`` written by the RealSense SDK (its ``/file_version`` and
    ``/device_<n>/...`` topics)."""
    import sqlite3

    path = Path(path)
    if path.suffix != ".db3" or not path.is_file():
        return False
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            names = {row[0] for row in db.execute("SELECT name FROM topics")}
    except sqlite3.Error:
        return False
    return "/file_version" in names and any(n.startswith("/device_") for n in names)


def open_source(spec: str, n_frames: int = 60):
    """A source from a command-line spec: a folder, a rosbag2 folder/file, a RealSense
    recording (``.bag``, or a ``.db3`` written by the RealSense SDK: played with
    :class:`RealSenseSource` when pyrealsense2 imports, else read as rosbag2),
    ``realsense`` (live) or ``synthetic[:N]`` (demo scene)."""
    if spec.startswith("synthetic"):
        from .synthetic import demo_scene

        arg = spec.split(":", 1)[1] if ":" in spec else None
        if spec != "synthetic" and arg is None or arg is not None and (
                not arg.isdigit() or len(arg) > 7):
            raise InputError(f"source: expected 'synthetic' or 'synthetic:N' with N >= 1 "
                             f"frames, got {spec[:40]!r}")
        n = int(arg) if arg is not None else n_frames
        if n < 1:
            raise InputError(f"source: synthetic:N needs N >= 1, got {n}")
        return demo_scene(n)
    if spec == "realsense":
        return RealSenseSource(n_frames=n_frames)
    p = Path(spec)
    if p.suffix == ".bag":
        return RealSenseSource(p)
    if is_realsense_recording(p):
        try:
            return RealSenseSource(p)
        except ImportError:
            return RosbagSource(p)
    if (p / "intrinsics.json").is_file():
        return FolderSource(p)
    if (p.is_dir() and (p / "metadata.yaml").is_file()) or p.suffix in (".db3", ".mcap"):
        return RosbagSource(p)
    raise ValueError(f"source: {spec!r} is not an RGB-D folder, rosbag2, RealSense recording, "
                     "'realsense' or 'synthetic[:N]'")
