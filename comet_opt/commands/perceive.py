"""``comet-opt perceive``: run the RGB-D perception pipeline over a source."""

from __future__ import annotations

import argparse
import json

from . import UsageError, int_at_least

NAME = "perceive"
HELP = "detect, track and group people in an RGB-D source; write per-frame JSON and images"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="RGB-D folder, rosbag2, RealSense .db3 recording "
                                       "(older SDKs: .bag), 'realsense' or 'synthetic[:N]'")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--detector", default="auto",
                        help="hog, yolo:MODEL.onnx, oracle (synthetic only) or auto "
                             "(oracle for synthetic, else hog)")
    parser.add_argument("--faces", choices=("auto", "mediapipe", "none"), default="auto",
                        help="face estimator (auto: mediapipe if its model is fetched)")
    parser.add_argument("--rule", default="persistent", help="group rule (params.rule)")
    parser.add_argument("--frames", type=int_at_least(1, 10**6), default=60,
                        help="frames for live/synthetic (>= 1)")
    parser.add_argument("--no-images", action="store_true", help="JSON only")


def run(args: argparse.Namespace) -> int:

    from comet_opt.core.errors import ParamsError
    from comet_opt.core.files import atomic_write, check_output_dir, write_json
    from comet_opt.core.params import CometParams

    from ..perception.annotate import annotate
    from ..perception.pipeline import PerceptionPipeline
    from ..perception.sources import open_source
    from ..perception.synthetic import OracleFaces, SyntheticSource

    out = check_output_dir(args.out, "--out")           # before opening anything
    try:
        params = CometParams(rule=args.rule)
    except ParamsError as exc:
        raise UsageError(f"--rule: {exc}") from None
    source = open_source(args.source, n_frames=args.frames)
    synthetic = isinstance(source, SyntheticSource)
    kind = args.detector
    if kind == "auto":
        kind = "oracle" if synthetic else "hog"
    detector = None
    if kind == "hog":
        from ..perception.detection import HOGDetector

        detector = HOGDetector()
    elif kind.startswith("yolo:"):
        from ..perception.detection import YoloOnnxDetector

        detector = YoloOnnxDetector(kind.split(":", 1)[1])
    elif kind != "oracle":
        raise UsageError(f"--detector: unknown detector {args.detector!r}")
    elif not synthetic:
        raise UsageError("--detector: oracle needs the synthetic source")
    faces = None
    if args.faces != "none" and not (synthetic and args.faces == "auto"):
        from ..perception.assets import AssetMissing
        from ..perception.faces import MediaPipeFaces

        try:
            faces = MediaPipeFaces()
        except AssetMissing as exc:
            if args.faces == "mediapipe":
                raise UsageError(f"--faces: {exc}") from None
    pipeline = PerceptionPipeline(detector, faces, params)
    n = 0
    for k, frame in enumerate(source):
        detections, frame_faces = None, None
        if synthetic:
            truth = source.truths[-1]
            if kind == "oracle":
                detections = truth.detections()
            if faces is None and args.faces != "none":
                frame_faces = OracleFaces(truth)
        result = pipeline.step(frame, detections, frame_faces)
        write_json(out / f"frame_{k:06d}.json", {"frame": k, **result.to_json()}, indent=None)
        if not args.no_images:
            image = annotate(frame.color, result)
            atomic_write(out / f"frame_{k:06d}.png", lambda tmp, img=image: _imwrite(tmp, img))
        n += 1
    print(json.dumps({"frames": n, "out": str(out)}))
    return 0


def _imwrite(path: str, image) -> None:
    import cv2

    if not cv2.imwrite(path, image):
        raise OSError(f"{path}: cannot write the image")
