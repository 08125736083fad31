"""Face position and 3-D orientation, and the interaction condition (paper §IV-A, eq. 7).

The paper uses OpenFace. Here: MediaPipe's face landmark network (``face_landmark.tflite``, 468
points, run by ``cv2.dnn``; the file comes from :mod:`comet_opt.perception.assets`) on a square
crop of the head region at the top of a person's box, then ``cv2.solvePnP`` (SQPnP) of six
landmarks against a generic 3-D face (:data:`FACE_MODEL`) gives the head pose. The face
orientation ``f_o`` is the model's outward normal (out of the face, through the nose) rotated
into the camera frame; ``f_p`` is the nose tip, its range rescaled to the depth image when the
depth there is valid (the generic face's size fixes PnP's range only roughly).

When no face is found (network face score below ``min_score``, a crop outside the image, PnP
failure) the person gets no face and ``C_i`` falls back to 0, as the paper says (SPEC §3).
The interaction condition itself (eq. 7) is :func:`comet_opt.method.cohesion.interacting`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from .frames import Intrinsics

__all__ = ["FACE_MODEL", "MEDIAPIPE_INDICES", "FacePose", "FaceEstimator", "head_pose",
           "project_face_model", "MediaPipeFaces", "head_crop"]

#: Generic face, metres, OpenCV object axes (x right in a frontal image, y down, z away from the
#: camera) with the nose tip at the origin: nose, chin, image-left eye outer corner, image-right
#: eye outer corner, image-left and image-right mouth corners (the usual 6-point head-pose model,
#: eye corners 87 mm apart).
FACE_MODEL = np.array([
    [0.0, 0.0, 0.0],
    [0.0, 0.0636, 0.0125],
    [-0.0433, -0.0327, 0.026],
    [0.0433, -0.0327, 0.026],
    [-0.0289, 0.0289, 0.0241],
    [0.0289, 0.0289, 0.0241],
])
#: The same six points in MediaPipe's 468-point face mesh.
MEDIAPIPE_INDICES = (1, 152, 33, 263, 61, 291)
#: Outward face normal in model axes (towards a camera that sees the face frontally).
FACE_FORWARD = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class FacePose:
    """A face in the camera's optical frame: nose-tip ``position`` (m), unit ``direction``."""

    position: np.ndarray
    direction: np.ndarray
    score: float = 1.0


class FaceEstimator(Protocol):
    def estimate(self, color: np.ndarray, depth: np.ndarray, box: np.ndarray,
                 intrinsics: Intrinsics, track_id: int) -> FacePose | None: ...


def project_face_model(rvec: np.ndarray, tvec: np.ndarray, intrinsics: Intrinsics
                       ) -> np.ndarray:
    """Image points ``(6, 2)`` of :data:`FACE_MODEL` under the pose ``(rvec, tvec)``."""
    pts, _ = cv2.projectPoints(FACE_MODEL, np.asarray(rvec, float), np.asarray(tvec, float),
                               intrinsics.K, None)
    return pts.reshape(-1, 2)


def head_pose(points: np.ndarray, intrinsics: Intrinsics, depth: np.ndarray | None = None
              ) -> FacePose | None:
    """Head pose from the six image points of :data:`FACE_MODEL` (``(6, 2)`` pixels).

    Returns ``None`` when PnP fails or puts the face behind the camera.
    """
    img = np.asarray(points, float).reshape(6, 2)
    if not np.all(np.isfinite(img)):
        return None
    ok, rvec, tvec = cv2.solvePnP(FACE_MODEL, img, intrinsics.K, None,
                                  flags=cv2.SOLVEPNP_SQPNP)
    if not ok or tvec[2, 0] <= 0:
        return None
    R, _ = cv2.Rodrigues(rvec)
    direction = R @ FACE_FORWARD
    position = tvec.reshape(3).copy()
    if depth is not None:
        u, v = (int(round(c)) for c in img[0])
        h, w = depth.shape
        if 0 <= u < w and 0 <= v < h:
            patch = depth[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3]
            valid = patch[patch > 0]
            if valid.size:
                position *= float(np.median(valid)) / position[2]
    return FacePose(position, direction / np.linalg.norm(direction))


def head_crop(box: np.ndarray, width: int, height: int, margin: float = 1.6
              ) -> tuple[int, int, int] | None:
    """Square head crop ``(x0, y0, side)`` at the top of a person box, or ``None`` if outside.

    The head is taken as the top eighth of a standing person's box, centred horizontally.
    """
    x0, y0, x1, y1 = (float(c) for c in box)
    h = y1 - y0
    head = h / 8.0
    side = int(round(head * margin))
    if side < 16:
        return None
    cx, cy = 0.5 * (x0 + x1), y0 + head / 2.0
    a, b = int(round(cx - side / 2)), int(round(cy - side / 2))
    a, b = max(a, 0), max(b, 0)
    if a + side > width or b + side > height:
        return None
    return a, b, side


class MediaPipeFaces:
    """Face landmarks by MediaPipe's ``face_landmark.tflite`` in ``cv2.dnn``, pose by PnP.

    Parameters
    ----------
    model : path, optional
        The ``.tflite`` file; default :func:`comet_opt.perception.assets.path`.
    min_score : float
        Minimum face-presence probability (the network's second output, a logit).
    """

    SIZE = 192

    def __init__(self, model: str | Path | None = None, min_score: float = 0.5) -> None:
        if model is None:
            from .assets import path

            model = path("face_landmark.tflite")
        self.net = cv2.dnn.readNetFromTFLite(str(model))
        self._outs = self.net.getUnconnectedOutLayersNames()
        self.min_score = float(min_score)

    def landmarks(self, crop_bgr: np.ndarray) -> tuple[np.ndarray, float]:
        """468 landmarks ``(468, 3)`` in crop pixels and the face probability."""
        img = cv2.resize(crop_bgr, (self.SIZE, self.SIZE))
        blob = cv2.dnn.blobFromImage(img, 1 / 255.0, swapRB=True)
        self.net.setInput(blob)
        outs = self.net.forward(self._outs)
        pts = next(o for o in outs if o.size == 1404).reshape(468, 3)
        logit = float(next(o for o in outs if o.size == 1).reshape(()))
        scale = crop_bgr.shape[1] / float(self.SIZE)
        return pts * [scale, scale, scale], 1.0 / (1.0 + math.exp(-logit))

    def estimate(self, color: np.ndarray, depth: np.ndarray, box: np.ndarray,
                 intrinsics: Intrinsics, track_id: int) -> FacePose | None:
        crop = head_crop(box, intrinsics.width, intrinsics.height)
        if crop is None:
            return None
        a, b, side = crop
        pts, score = self.landmarks(color[b:b + side, a:a + side])
        if score < self.min_score:
            return None
        six = pts[list(MEDIAPIPE_INDICES), :2] + [a, b]
        pose = head_pose(six, intrinsics, depth)
        if pose is None:
            return None
        return FacePose(pose.position, pose.direction, score)
