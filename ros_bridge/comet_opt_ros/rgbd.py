"""People from the RGB-D topics, through ``comet_opt.perception`` inside the node.

``people_source: rgbd`` subscribes the colour image, the depth image registered to it and the
colour ``CameraInfo``. Each colour image is paired with the depth image nearest in time (within
``max_skew`` s) and becomes a :class:`comet_opt.perception.frames.RGBDFrame` with the robot's
latest odometry, so that the pipeline (HOG detection, SORT tracking, depth localisation, a
Kalman walking-vector filter per track in the odometry frame) returns people with ids and
velocities in the world frame. Detection costs 13-50 ms per 640x480 frame on these machines
(NOTES.md), so frames are processed at most every ``min_interval`` seconds and the newest frame
wins; the control loop keeps its rate in between.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from sensor_msgs.msg import CameraInfo, Image

from .conversions import (
    OdometryState,
    depth_to_metres,
    image_to_array,
    intrinsics_from_camera_info,
    time_to_seconds,
)

__all__ = ["bgr_from_image", "frame_from_messages", "RGBDPeople"]


def bgr_from_image(msg: Image) -> np.ndarray:
    """A colour ``Image`` as a BGR uint8 array ``(h, w, 3)`` (OpenCV order)."""
    arr = image_to_array(msg)
    enc = msg.encoding
    if enc == "bgr8":
        return arr
    if enc == "rgb8":
        return np.ascontiguousarray(arr[:, :, ::-1])
    if enc == "bgra8":
        return np.ascontiguousarray(arr[:, :, :3])
    if enc == "rgba8":
        return np.ascontiguousarray(arr[:, :, 2::-1])
    if enc in ("mono8", "8UC1"):
        return np.repeat(arr[:, :, None], 3, axis=2)
    raise ValueError(f"color.encoding: expected a colour encoding, got {enc!r}")


def frame_from_messages(color: Image, depth: Image, info: CameraInfo,
                        odometry: OdometryState | None):
    """An :class:`~comet_opt.perception.frames.RGBDFrame` from the three messages."""
    from comet_opt.perception.frames import Intrinsics, Odometry, RGBDFrame

    fx, fy, cx, cy = intrinsics_from_camera_info(info)
    K = Intrinsics(int(color.width), int(color.height), fx, fy, cx, cy)
    odo = None if odometry is None else Odometry(float(odometry.position[0]),
                                                 float(odometry.position[1]),
                                                 float(odometry.heading))
    return RGBDFrame(bgr_from_image(color), depth_to_metres(depth), K,
                     time_to_seconds(color.header.stamp), odo)


class RGBDPeople:
    """Subscriptions and the perception pipeline for one node (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The planner node (its ``_odom`` attribute holds the latest :class:`OdometryState`).
    topics : mapping
        ``color_topic``, ``depth_topic`` and ``camera_info_topic``.
    deliver : callable
        ``deliver(people, stamp, groups)`` hands the people and their tracked groups
        (:class:`~comet_opt.core.planning.KnownGroup`) to the node.
    callback_group : rclpy callback group, optional
        Where the subscriptions run (the node's perception group, apart from its safety and
        planning callbacks).
    """

    def __init__(self, node, topics: Mapping[str, str],
                 deliver: Callable[..., None], max_skew: float = 0.1,
                 min_interval: float = 0.2, callback_group=None) -> None:
        from rclpy.qos import qos_profile_sensor_data

        from comet_opt.perception.detection import HOGDetector
        from comet_opt.perception.pipeline import PerceptionPipeline

        self.node = node
        self.deliver = deliver
        self.max_skew = max_skew
        self.min_interval = min_interval
        self.pipeline = PerceptionPipeline(HOGDetector(), params=node.settings.comet)
        self._info: CameraInfo | None = None
        self._depth: list[Image] = []
        self._last = -np.inf
        node.create_subscription(Image, topics["color_topic"], self._on_color,
                                 qos_profile_sensor_data, callback_group=callback_group)
        node.create_subscription(Image, topics["depth_topic"], self._on_depth,
                                 qos_profile_sensor_data, callback_group=callback_group)
        node.create_subscription(CameraInfo, topics["camera_info_topic"], self._on_info,
                                 qos_profile_sensor_data, callback_group=callback_group)

    def _on_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _on_depth(self, msg: Image) -> None:
        self._depth = (self._depth + [msg])[-5:]

    def _on_color(self, msg: Image) -> None:
        t = time_to_seconds(msg.header.stamp)
        if self._info is None or not self._depth or t - self._last < self.min_interval:
            return
        skew = [abs(time_to_seconds(d.header.stamp) - t) for d in self._depth]
        k = int(np.argmin(skew))
        if skew[k] > self.max_skew:
            return
        try:
            frame = frame_from_messages(msg, self._depth[k], self._info, self.node._odom)
            out = self.pipeline.step(frame)
        except ValueError as exc:
            self.node.get_logger().warning(f"rgbd frame skipped: {exc}",
                                           throttle_duration_sec=5.0)
            return
        self._last = t
        self.deliver(list(out.people), t, out.known_groups)
