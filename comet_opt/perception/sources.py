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

import json
import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .frames import Intrinsics, Odometry, RGBDFrame

__all__ = ["FolderSource", "RosbagSource", "RealSenseSource", "open_source",
           "write_folder_frame"]


def _intrinsics(data: dict, where: str) -> Intrinsics:
    try:
        return Intrinsics(*(data[k] for k in ("width", "height", "fx", "fy", "cx", "cy")))
    except KeyError as exc:
        raise ValueError(f"{where}: missing field {exc.args[0]!r}") from None


class FolderSource:
    """Frames from a folder of colour and depth images (module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        meta_path = self.root / "intrinsics.json"
        if not meta_path.is_file():
            raise ValueError(f"{self.root}: no intrinsics.json (not an RGB-D folder)")
        meta = json.loads(meta_path.read_text())
        self.intrinsics = _intrinsics(meta, str(meta_path))
        self.depth_scale = float(meta.get("depth_scale", 0.001))
        self.fps = float(meta.get("fps", 15.0))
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


def _image(msg) -> np.ndarray:
    enc = msg.encoding.lower()
    data = np.frombuffer(bytes(msg.data), dtype={"16uc1": np.uint16, "mono16": np.uint16,
                                                 "32fc1": np.float32}.get(enc, np.uint8))
    if enc in ("bgr8", "rgb8"):
        img = data.reshape(msg.height, msg.step // 3 if msg.step else msg.width, 3)
        img = img[:, :msg.width]
        return img[:, :, ::-1].copy() if enc == "rgb8" else img.copy()
    if enc in ("16uc1", "mono16"):
        return data.reshape(msg.height, -1)[:, :msg.width].astype(np.float32) * 1e-3
    if enc == "32fc1":
        return data.reshape(msg.height, -1)[:, :msg.width].astype(np.float32)
    raise ValueError(f"rosbag image: unsupported encoding {msg.encoding!r}")


class RosbagSource:
    """Frames from a rosbag2 recording (``.db3`` or ``.mcap`` folder), read with ``rosbags``."""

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
        images = by_type.get("sensor_msgs/msg/Image", [])
        if topics["color"] is None:
            topics["color"] = next((t for t in images if "color" in t or "rgb" in t), None)
        if topics["depth"] is None:
            topics["depth"] = next((t for t in images if "depth" in t), None)
        if topics["info"] is None:
            infos = by_type.get("sensor_msgs/msg/CameraInfo", [])
            topics["info"] = next((t for t in infos if "color" in t or "rgb" in t),
                                  infos[0] if infos else None)
        if topics["odom"] is None:
            odoms = by_type.get("nav_msgs/msg/Odometry", [])
            topics["odom"] = odoms[0] if odoms else None
        for key in ("color", "depth", "info"):
            if topics[key] is None:
                raise ValueError(f"{self.path}: no {key} topic found (pass {key}_topic)")
        return topics

    def __iter__(self) -> Iterator[RGBDFrame]:
        from rosbags.highlevel import AnyReader

        with AnyReader([self.path]) as reader:
            topics = self._guess(reader.connections)
            wanted = [c for c in reader.connections if c.topic in topics.values()]
            colors, depths, odoms = [], [], []
            K: Intrinsics | None = None
            for conn, _, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == topics["info"] and K is None:
                    k = np.asarray(msg.k, float)
                    K = Intrinsics(msg.width, msg.height, k[0], k[4], k[2], k[5])
                elif conn.topic == topics["color"]:
                    colors.append((_stamp(msg), _image(msg)))
                elif conn.topic == topics["depth"]:
                    depths.append((_stamp(msg), _image(msg)))
                elif conn.topic == topics["odom"]:
                    q = msg.pose.pose.orientation
                    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
                    p = msg.pose.pose.position
                    odoms.append((_stamp(msg), Odometry(p.x, p.y, yaw)))
        if K is None:
            raise ValueError(f"{self.path}: no CameraInfo message on {topics['info']}")
        dt = np.array([t for t, _ in depths])
        ot = np.array([t for t, _ in odoms])
        for t, color in colors:
            if not dt.size:
                break
            j = int(np.argmin(np.abs(dt - t)))
            if abs(dt[j] - t) > self.max_skew:
                continue
            odo = None
            if ot.size:
                i = int(np.searchsorted(ot, t + 1e-9)) - 1
                odo = odoms[max(i, 0)][1]
            yield RGBDFrame(color, depths[j][1], K, t, odo)


class RealSenseSource:
    """A live Intel RealSense camera, or a RealSense recording (``.bag``), via ``pyrealsense2``.

    Depth is aligned to colour; its unit is the device's depth scale. Needs the optional extra
    ``[realsense]`` (``pyrealsense2``, which needs Debian's ``libusb-1.0-0``).
    """

    def __init__(self, recording: str | Path | None = None, width: int = 640, height: int = 480,
                 fps: int = 15, n_frames: int | None = None) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise ImportError(
                "RealSense source needs pyrealsense2: pip install 'comet-opt[realsense]' "
                f"(it also needs the system library libusb-1.0-0); import failed: {exc}"
            ) from None
        self.rs = rs
        self.recording, self.size, self.fps = recording, (width, height), fps
        self.n_frames = n_frames

    def __iter__(self) -> Iterator[RGBDFrame]:
        rs = self.rs
        pipe, cfg = rs.pipeline(), rs.config()
        if self.recording is not None:
            cfg.enable_device_from_file(str(self.recording), repeat_playback=False)
        else:
            w, h = self.size
            cfg.enable_stream(rs.stream.color, w, h, rs.format.bgr8, self.fps)
            cfg.enable_stream(rs.stream.depth, w, h, rs.format.z16, self.fps)
        profile = pipe.start(cfg)
        scale = profile.get_device().first_depth_sensor().get_depth_scale()
        align = rs.align(rs.stream.color)
        try:
            k = 0
            while self.n_frames is None or k < self.n_frames:
                ok, frames = pipe.try_wait_for_frames(1000)
                if not ok:
                    break
                frames = align.process(frames)
                c, d = frames.get_color_frame(), frames.get_depth_frame()
                if not c or not d:
                    continue
                intr = c.profile.as_video_stream_profile().intrinsics
                K = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)
                color = np.asanyarray(c.get_data()).copy()
                depth = np.asanyarray(d.get_data()).astype(np.float32) * scale
                yield RGBDFrame(color, depth, K, c.get_timestamp() * 1e-3)
                k += 1
        finally:
            pipe.stop()


def open_source(spec: str, n_frames: int = 60):
    """A source from a command-line spec: a folder, a rosbag2 folder/file, a ``.bag``
    RealSense recording, ``realsense`` (live) or ``synthetic[:N]`` (demo scene)."""
    if spec.startswith("synthetic"):
        from .synthetic import demo_scene

        n = int(spec.split(":", 1)[1]) if ":" in spec else n_frames
        return demo_scene(n)
    if spec == "realsense":
        return RealSenseSource(n_frames=n_frames)
    p = Path(spec)
    if p.suffix == ".bag":
        return RealSenseSource(p)
    if (p / "intrinsics.json").is_file():
        return FolderSource(p)
    if (p.is_dir() and (p / "metadata.yaml").is_file()) or p.suffix in (".db3", ".mcap"):
        return RosbagSource(p)
    raise ValueError(f"source: {spec!r} is not an RGB-D folder, rosbag2, .bag, 'realsense' "
                     "or 'synthetic[:N]'")
