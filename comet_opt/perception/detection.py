"""People detectors: ``detect(color) -> list[Detection]`` on a BGR image.

* :class:`HOGDetector` — OpenCV's HOG + linear SVM people detector (Dalal & Triggs), the default:
  it needs no download (``opencv-contrib-python-headless`` has ``HOGDescriptor``; the plain
  headless 5.x wheel does not, NOTES).
* :class:`YoloOnnxDetector` — a YOLOv8-style ONNX model the user supplies (no wheel ships
  weights), run by onnxruntime when installed, else by ``cv2.dnn``. The output
  ``(1, 4 + n_classes, n_anchors)`` is decoded by :func:`decode_yolov8`: boxes ``cx, cy, w, h``
  in input pixels, class scores without objectness; only the person class is kept, the letterbox
  is undone and overlapping boxes are removed by NMS.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from comet_opt.core.errors import InputError

__all__ = ["Detection", "Detector", "HOGDetector", "YoloOnnxDetector", "decode_yolov8",
           "letterbox"]


@dataclass(frozen=True)
class Detection:
    """A person box ``(x0, y0, x1, y1)`` in image pixels and its confidence."""

    box: np.ndarray
    score: float

    def __post_init__(self) -> None:
        b = np.asarray(self.box, float).reshape(4)
        object.__setattr__(self, "box", b)
        object.__setattr__(self, "score", float(self.score))


class Detector(Protocol):
    name: str

    def detect(self, color: np.ndarray) -> list[Detection]: ...


def _nms(boxes: np.ndarray, scores: np.ndarray, score_threshold: float,
         iou_threshold: float) -> list[int]:
    if len(boxes) == 0:
        return []
    xywh = [[float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])] for b in boxes]
    keep = cv2.dnn.NMSBoxes(xywh, [float(s) for s in scores], score_threshold, iou_threshold)
    return sorted(int(k) for k in np.asarray(keep).reshape(-1))


class HOGDetector:
    """OpenCV HOG people detector (64x128 window).

    Parameters
    ----------
    scale : float
        Image-pyramid scale step (NOTES: 1.05 ~50 ms, 1.2 ~13-25 ms on 640x480).
    stride : int
        Window stride (pixels).
    score_threshold : float
        Minimum SVM score kept.
    nms_iou : float
        IoU above which the weaker of two boxes is dropped.
    """

    name = "hog"

    def __init__(self, scale: float = 1.1, stride: int = 8, score_threshold: float = 0.3,
                 nms_iou: float = 0.45) -> None:
        if not hasattr(cv2, "HOGDescriptor"):
            raise ImportError("this OpenCV build has no HOGDescriptor: install "
                              "opencv-contrib-python-headless (extra [perception])")
        if scale <= 1.0:
            raise ValueError("hog.scale: must be > 1")
        self.hog = cv2.HOGDescriptor()
        self.hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
        self.scale, self.stride = float(scale), int(stride)
        self.score_threshold, self.nms_iou = float(score_threshold), float(nms_iou)

    def detect(self, color: np.ndarray) -> list[Detection]:
        rects, weights = self.hog.detectMultiScale(
            color, winStride=(self.stride, self.stride), padding=(8, 8), scale=self.scale)
        if len(rects) == 0:
            return []
        rects = np.asarray(rects, float).reshape(-1, 4)
        scores = np.asarray(weights, float).reshape(-1)
        boxes = np.column_stack([rects[:, 0], rects[:, 1], rects[:, 0] + rects[:, 2],
                                 rects[:, 1] + rects[:, 3]])
        keep = _nms(boxes, scores, self.score_threshold, self.nms_iou)
        return [Detection(boxes[k], scores[k]) for k in keep]


def letterbox(color: np.ndarray, size: int) -> tuple[np.ndarray, float, float, float]:
    """Resize keeping the aspect ratio and pad to ``size x size`` (grey 114), as YOLO does.

    Returns the padded image, the scale and the left/top padding (pixels).
    """
    h, w = color.shape[:2]
    r = min(size / h, size / w)
    nw, nh = int(round(w * r)), int(round(h * r))
    resized = cv2.resize(color, (nw, nh), interpolation=cv2.INTER_LINEAR)
    left, top = (size - nw) // 2, (size - nh) // 2
    out = np.full((size, size, 3), 114, np.uint8)
    out[top:top + nh, left:left + nw] = resized
    return out, r, float(left), float(top)


def decode_yolov8(output: np.ndarray, scale: float = 1.0, pad: tuple[float, float] = (0, 0),
                  person_class: int = 0, score_threshold: float = 0.25,
                  nms_iou: float = 0.45, image_size: tuple[int, int] | None = None
                  ) -> list[Detection]:
    """Decode a YOLOv8 head output ``(1, 4 + C, N)`` (or ``(4 + C, N)``, or ``(N, 4 + C)``).

    Rows 0-3 are ``cx, cy, w, h`` in network-input pixels; rows ``4..`` are class scores
    (already sigmoid, no objectness). A box is kept when ``person_class`` is its best class and
    its score is at least ``score_threshold``; the letterbox (``scale``, ``pad``) is undone and
    the boxes are clipped to ``image_size = (width, height)`` when given.
    """
    out = np.asarray(output, dtype=np.float32)
    if out.ndim == 3:
        out = out[0]
    if out.ndim != 2 or min(out.shape) < 5:
        raise ValueError(f"yolo output: expected (1, 4 + classes, anchors), got {output.shape}")
    if out.shape[0] > out.shape[1]:          # (N, 4 + C) layout
        out = out.T
    n_classes = out.shape[0] - 4
    if not 0 <= person_class < n_classes:
        raise ValueError(f"yolo: person_class {person_class} not among {n_classes} classes")
    cls = out[4:]
    best = np.argmax(cls, axis=0)
    score = cls[person_class]
    sel = (best == person_class) & (score >= score_threshold)
    if not np.any(sel):
        return []
    cx, cy, w, h = out[:4, sel]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    boxes = (boxes - [pad[0], pad[1], pad[0], pad[1]]) / scale
    if image_size is not None:
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, image_size[0])
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, image_size[1])
    scores = score[sel]
    keep = _nms(boxes, scores, score_threshold, nms_iou)
    return [Detection(boxes[k], scores[k]) for k in keep]


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return (lines[0] if lines else type(exc).__name__)[:200]


def _bad_model(model: Path, exc: BaseException) -> InputError:
    return InputError(f"yolo model: {model} is not a readable ONNX model ({_first_line(exc)})")


class YoloOnnxDetector:
    """A YOLOv8-style ONNX person detector (the model file is the user's).

    Parameters
    ----------
    model : path
        The ``.onnx`` file (input ``1x3xSxS`` RGB in [0, 1], output ``1x(4+C)xN``).
    input_size : int
        ``S``; read from the model when it is static.
    backend : str
        ``auto`` (onnxruntime if installed, else ``cv2.dnn``), ``onnxruntime`` or ``opencv``.
    """

    def __init__(self, model: str | Path, input_size: int | None = None,
                 backend: str = "auto", person_class: int = 0, score_threshold: float = 0.25,
                 nms_iou: float = 0.45) -> None:
        model = Path(model)
        if not model.is_file():
            raise FileNotFoundError(f"yolo model: {model} not found (supply a YOLOv8 .onnx file)")
        if backend not in ("auto", "onnxruntime", "opencv"):
            raise ValueError("yolo.backend: must be auto, onnxruntime or opencv")
        self.person_class, self.score_threshold, self.nms_iou = (
            int(person_class), float(score_threshold), float(nms_iou))
        self._session = None
        if backend in ("auto", "onnxruntime"):
            try:
                import onnxruntime as ort
            except ImportError:
                if backend == "onnxruntime":
                    raise
            else:
                try:
                    self._session = ort.InferenceSession(str(model),
                                                         providers=["CPUExecutionProvider"])
                except Exception as exc:  # noqa: BLE001 - onnxruntime's errors are not typed
                    raise _bad_model(model, exc) from None
                inp = self._session.get_inputs()[0]
                self._input_name = inp.name
                shape = inp.shape
                if input_size is None and isinstance(shape[-1], int):
                    input_size = int(shape[-1])
        if self._session is None:
            try:
                self._net = cv2.dnn.readNetFromONNX(str(model))
            except cv2.error as exc:
                raise _bad_model(model, exc) from None
        self.backend = "onnxruntime" if self._session is not None else "opencv"
        self.name = f"yolo-{self.backend}"
        self.input_size = int(input_size or 640)

    def raw(self, color: np.ndarray) -> tuple[np.ndarray, float, float, float]:
        """Network output for a BGR image, with the letterbox scale and padding."""
        img, r, left, top = letterbox(color, self.input_size)
        blob = cv2.dnn.blobFromImage(img, 1 / 255.0, swapRB=True)
        try:
            if self._session is not None:
                out = self._session.run(None, {self._input_name: blob})[0]
            else:
                self._net.setInput(blob)
                out = self._net.forward()
        except Exception as exc:  # noqa: BLE001 - backend errors are not typed
            raise InputError(f"yolo model: cannot run on a {self.input_size}x{self.input_size} "
                             f"image ({_first_line(exc)})") from None
        return np.asarray(out), r, left, top

    def detect(self, color: np.ndarray) -> list[Detection]:
        out, r, left, top = self.raw(color)
        h, w = color.shape[:2]
        return decode_yolov8(out, r, (left, top), self.person_class, self.score_threshold,
                             self.nms_iou, image_size=(w, h))
