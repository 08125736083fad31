"""Perception timings in one run: the pipeline without the detector for 5/20/50 people
(target < 5 ms per frame for 20), each detector's frames per second at 640x480, and the face
landmark model per face.

    python benchmarks/bench_perception.py [--json] [--frames N] [--yolo MODEL.onnx]

Without --yolo, the YOLO rows use a randomly initialised tiny network exported to ONNX (its
speed says nothing about YOLOv8n; NOTES measured ~60-80 ms for YOLOv8n in cv2.dnn).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from comet_opt.perception import PerceptionPipeline
from comet_opt.perception.detection import HOGDetector, YoloOnnxDetector
from comet_opt.perception.synthetic import SyntheticPerson, SyntheticScene


def crowd(n: int, seed: int = 0) -> SyntheticScene:
    rng = np.random.default_rng(seed)
    people = []
    for i in range(n):
        x = rng.uniform(2.0, 9.0)
        y = rng.uniform(-0.6, 0.6) * x
        heading = rng.uniform(-math.pi, math.pi)
        speed = rng.uniform(0.0, 1.3)
        people.append(SyntheticPerson(i + 1, (x, y), (speed * math.cos(heading),
                                                     speed * math.sin(heading))))
    return SyntheticScene(people, robot_velocity=(0.3, 0.0), seed=seed)


def bench_pipeline(n: int, frames: int) -> dict:
    scene = crowd(n)
    rendered = [scene.render(k / 15.0) for k in range(frames)]
    pipe = PerceptionPipeline()
    times, people = [], []
    for k, (frame, truth) in enumerate(rendered):
        dets = truth.detections(min_visible=0.3)
        t0 = time.perf_counter()
        out = pipe.step(frame, dets)
        dt = (time.perf_counter() - t0) * 1e3
        if k >= 3:                                   # tracks confirmed, filters warm
            times.append(dt)
            people.append(len(out.people))
    return {"stage": "pipeline (no detector, no faces)", "people": n,
            "people_out": round(statistics.mean(people), 1),
            "median_ms": round(statistics.median(times), 3),
            "p90_ms": round(float(np.percentile(times, 90)), 3),
            "fps": round(1e3 / statistics.median(times), 1)}


def bench_detector(name: str, det, image: np.ndarray, repeats: int) -> dict:
    det.detect(image)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        det.detect(image)
        times.append((time.perf_counter() - t0) * 1e3)
    med = statistics.median(times)
    return {"stage": f"detector {name}", "people": None, "median_ms": round(med, 2),
            "p90_ms": round(float(np.percentile(times, 90)), 2), "fps": round(1e3 / med, 1)}


def random_yolo(path: Path) -> Path | None:
    try:
        import torch
    except ImportError:
        return None

    class Tiny(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.body = torch.nn.Sequential(
                torch.nn.Conv2d(3, 16, 3, 2, 1), torch.nn.SiLU(),
                torch.nn.Conv2d(16, 32, 3, 2, 1), torch.nn.SiLU(),
                torch.nn.Conv2d(32, 64, 3, 2, 1), torch.nn.SiLU(),
                torch.nn.Conv2d(64, 84, 3, 1, 1))

        def forward(self, x):
            y = self.body(x).flatten(2)
            return torch.cat([torch.sigmoid(y[:, :4]) * 640, torch.sigmoid(y[:, 4:])], 1)

    torch.manual_seed(0)
    torch.onnx.export(Tiny().eval(), torch.rand(1, 3, 640, 640), str(path), opset_version=17,
                      input_names=["images"], output_names=["output0"], dynamo=False)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--frames", type=int, default=33, help="frames per crowd size")
    ap.add_argument("--repeats", type=int, default=8, help="detector calls")
    ap.add_argument("--yolo", help="a YOLOv8 .onnx model to time (default: random tiny net)")
    args = ap.parse_args()
    rows = [bench_pipeline(n, args.frames) for n in (5, 20, 50)]
    image = crowd(8).render(0.0)[0].color
    rows.append(bench_detector("hog scale 1.05", HOGDetector(scale=1.05), image, args.repeats))
    rows.append(bench_detector("hog scale 1.2", HOGDetector(scale=1.2), image, args.repeats))
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(args.yolo) if args.yolo else random_yolo(Path(tmp) / "tiny.onnx")
        label = Path(args.yolo).name if args.yolo else "random tiny net"
        if model is not None:
            for backend in ("onnxruntime", "opencv"):
                det = YoloOnnxDetector(model, 640, backend)
                rows.append(bench_detector(f"yolo {backend} ({label})", det, image,
                                           args.repeats))
    try:
        from comet_opt.perception.faces import MediaPipeFaces

        faces = MediaPipeFaces()
        crop = image[100:200, 300:400].copy()
        faces.landmarks(crop)
        t = []
        for _ in range(args.repeats * 3):
            t0 = time.perf_counter()
            faces.landmarks(crop)
            t.append((time.perf_counter() - t0) * 1e3)
        med = statistics.median(t)
        rows.append({"stage": "face landmarks (per face)", "people": None,
                     "median_ms": round(med, 2), "p90_ms": round(float(np.percentile(t, 90)), 2),
                     "fps": round(1e3 / med, 1)})
    except FileNotFoundError as exc:
        rows.append({"stage": f"face landmarks: skipped ({exc})", "people": None,
                     "median_ms": None, "p90_ms": None, "fps": None})
    if args.json:
        print(json.dumps(rows))
        return
    print(f"{'stage':<44}{'people':>7}{'located':>8}{'median ms':>11}{'p90 ms':>9}{'fps':>8}")
    for r in rows:
        fmt = lambda v: "-" if v is None else str(v)  # noqa: E731
        print(f"{r['stage']:<44}{fmt(r['people']):>7}{fmt(r.get('people_out')):>8}"
              f"{fmt(r['median_ms']):>11}"
              f"{fmt(r['p90_ms']):>9}{fmt(r['fps']):>8}")
    print("target: pipeline < 5 ms per frame for 20 people")


if __name__ == "__main__":
    main()
