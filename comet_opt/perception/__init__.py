"""Perception from an RGB-D camera (paper §IV-A): detection, tracking, localisation, walking
vectors, faces, then groups and cohesion through the core. Install with the ``[perception]``
extra; see ``docs/perception.md``.
"""

from .detection import Detection, HOGDetector, YoloOnnxDetector, decode_yolov8
from .frames import CameraMount, Intrinsics, Odometry, RGBDFrame
from .localisation import LocalisationSettings, linear_fov_error, locate
from .pipeline import Perception, PerceptionPipeline, PipelineSettings
from .tracking import SortSettings, SortTracker

__all__ = ["Detection", "HOGDetector", "YoloOnnxDetector", "decode_yolov8", "CameraMount",
           "Intrinsics", "Odometry", "RGBDFrame", "LocalisationSettings", "linear_fov_error",
           "locate", "Perception", "PerceptionPipeline", "PipelineSettings", "SortTracker",
           "SortSettings"]
