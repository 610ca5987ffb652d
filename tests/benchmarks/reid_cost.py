"""Cost of the ReID embedders: per crop and per frame, thread and layout settings, in the tracker against the
detector on the demo clip and a real clip, crop skipping, and `traffic-job demo` end to end.

    python tests/benchmarks/reid_cost.py                  # embed(frame, boxes) for 1 / 8 / 32 boxes, all embedders
    python tests/benchmarks/reid_cost.py --settings       # torch threads x input layout (before / after)
    python tests/benchmarks/reid_cost.py --clips          # appearance ms/frame in the tracker vs the detector
    python tests/benchmarks/reid_cost.py --demo           # traffic-job demo --detector noisy-gt, 30 s clip
    python tests/benchmarks/reid_cost.py --clips --json --frames 300

Every timing is given twice: ``wall`` (best of the repeats, or the total) and ``cpu`` (CPU seconds of the
measuring thread, or of the process for multi-threaded work). On the shared runner other jobs keep the load
average at 6-9 on 2 cores, so wall times there are 2-5x the CPU times and vary from run to run; the CPU times
are the stable figure to compare.

``--clips`` tracks the demo clip (synthetic, seed 2026, noisy ground truth as detections, scored against the
ground truth) and the real clip ``../shared/data/videos/saoyan_vehiclecounting/test.mp4`` with its yolov5n
detections, each with the demo ResNet36 and CNN and with a full-width (paper-size, random weights) ResNet36, crop
skipping off and on, and times the detectors on the same frames: the demo detector
(``app/detect/weights/demo_yolov5n_aifi.pt`` or ``--detector``) at its own input size on the demo clip, and the
official yolov5n at 640 on the real clip.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(Path(__file__).parent)]


from app.common.motfile import read_mot, rows_from_points  # noqa: E402
from app.config import DetectorConfig, TrackerConfig  # noqa: E402
from app.evaluate.mot import evaluate_sequence  # noqa: E402
from app.reid.crops import cut_crops  # noqa: E402
from app.reid.deepsort_cnn import DeepSortCNN  # noqa: E402
from app.reid.demo import DEMO_WEIGHTS  # noqa: E402
from app.reid.embedder import OnnxEmbedder, TorchEmbedder, load_embedder  # noqa: E402
from app.reid.resnet36 import ResNet36  # noqa: E402
from app.track.mot_tracking import detections_per_frame  # noqa: E402
from app.track.tracker import Tracker  # noqa: E402
from app.values import Detections  # noqa: E402
from app.video.reader import read_frames  # noqa: E402
from app.video.scene import SceneSpec  # noqa: E402
from app.video.synthetic import noisy_detections, render_scene  # noqa: E402

SHARED = ROOT.parent / "shared/data"
OSNET = SHARED / "weights/osnet-x0_25-msmt17/osnet_x0_25_msmt17.onnx"
YOLOV5N = SHARED / "weights/yolov5n-coco/yolov5n.pt"
REAL_CLIP = SHARED / "videos/saoyan_vehiclecounting/test.mp4"
REAL_DETS = SHARED / "videos/saoyan_vehiclecounting/test.yolov5n.det.txt"
DEMO_DETECTOR = ROOT / "app/detect/weights/demo_yolov5n_aifi.pt"
DEMO_SEED = 2026
BATCHES = (1, 8, 32)


SKIP = {"reid_skip_iou": 0.6, "reid_skip_other_iou": 0.1, "reid_refresh_frames": 5}


def random_boxes(rng: np.random.Generator, n: int, width: int, height: int) -> np.ndarray:
    """(n, 4) vehicle-like boxes: 40-400 px wide, 0.4-0.8 as high, inside the frame."""
    w = rng.uniform(40, min(400, width - 1), n)
    h = w * rng.uniform(0.4, 0.8, n)
    x1 = rng.uniform(0, width - w)
    y1 = rng.uniform(0, np.maximum(height - h, 1))
    return np.stack([x1, y1, x1 + w, y1 + h], axis=1).astype(np.float32)


def timed(fn, repeats: int) -> tuple[float, float]:
    """(best wall ms, median thread-CPU ms) of ``repeats`` calls after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.thread_time()
        fn()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - w)
    return 1e3 * min(wall), 1e3 * float(np.median(cpu))


def embedders(threads: int) -> dict[str, object]:
    torch.manual_seed(0)
    found: dict[str, object] = {
        "resnet36 (Table 3, width 32, 512-d)": TorchEmbedder(ResNet36(), threads=threads),
        "cnn (Table 2, width 32, 128-d)": TorchEmbedder(DeepSortCNN(), threads=threads),
    }
    for kind, path in DEMO_WEIGHTS.items():
        if path.is_file():
            embedder = load_embedder(kind, path)
            embedder.threads = threads
            found[f"demo {kind} (width 8)"] = embedder
    if OSNET.is_file():
        found["osnet x0.25 onnx (256x128)"] = OnnxEmbedder(OSNET, threads=threads)
    return found


def micro(args) -> dict:
    """embed(frame, boxes) on a 1280 x 720 frame: ms per frame and per crop for 1, 8 and 32 boxes."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    rows = []
    for name, embedder in embedders(args.threads).items():
        row = {"embedder": name, "dim": embedder.dim}
        for n in BATCHES:
            boxes = random_boxes(rng, n, 1280, 720)
            wall, cpu = timed(lambda embedder=embedder, boxes=boxes: embedder.embed(frame, boxes), args.repeats)
            row |= {f"wall_ms_{n}": round(wall, 2), f"cpu_ms_{n}": round(cpu, 2)}
            row[f"cpu_ms_per_crop_{n}"] = round(cpu / n, 2)
        rows.append(row)
    big = rng.integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    cutting = {}
    for n in BATCHES:
        boxes = random_boxes(rng, n, 1920, 1080)
        cutting[n] = round(timed(lambda boxes=boxes: cut_crops(big, boxes, (64, 128)), args.repeats)[1], 3)
    return {"threads": args.threads, "embedders": rows, "cut_crops_cpu_ms_1080p": cutting}


def settings(args) -> dict:
    """The demo ResNet36 and a width-32 ResNet36 on 8 boxes of a 640 x 360 frame under each torch thread count
    and input layout; (2 threads, NCHW) is what the embedder did before, (1, channels-last) what it does now."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (360, 640, 3), dtype=np.uint8)
    boxes = random_boxes(rng, 8, 640, 360)
    torch.manual_seed(0)
    nets = {"resnet36 width 32": ResNet36()}
    if DEMO_WEIGHTS["resnet36"].is_file():
        nets["demo resnet36 width 8"] = load_embedder("resnet36", DEMO_WEIGHTS["resnet36"]).model
    rows = []
    before = torch.get_num_threads()
    for name, net in nets.items():
        for threads in (2, 1):
            for channels_last in (False, True):
                embedder = TorchEmbedder(net, threads=threads, channels_last=channels_last)
                wall, _ = timed(lambda embedder=embedder: embedder.embed(frame, boxes), args.repeats)
                c = time.process_time()
                for _ in range(args.repeats):
                    embedder.embed(frame, boxes)
                cpu = 1e3 * (time.process_time() - c) / args.repeats
                rows.append({"net": name, "threads": threads, "layout": "channels_last" if channels_last else "NCHW",
                             "wall_ms_best": round(wall, 2), "process_cpu_ms": round(cpu, 2)})  # fmt: skip
    torch.set_num_threads(before)
    return {"boxes": 8, "frame": "640x360", "rows": rows}


class TimedEmbedder:
    """Wraps an Embedder and adds up its calls, crops, wall and thread-CPU seconds."""

    def __init__(self, embedder) -> None:
        self.embedder = embedder
        self.dim = embedder.dim
        self.crops = 0
        self.wall = 0.0
        self.cpu = 0.0

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        w, c = time.perf_counter(), time.thread_time()
        out = self.embedder.embed(image, xyxy)
        self.cpu += time.thread_time() - c
        self.wall += time.perf_counter() - w
        self.crops += len(xyxy)
        return out


def track_clip(video: Path, dets: list, embedder, config: TrackerConfig, max_frames: int, gt=None) -> dict:
    """Track up to ``max_frames`` frames of ``video``; appearance cost per frame, and scores when ``gt`` is given."""
    timer = TimedEmbedder(embedder) if embedder is not None else None
    tracker = Tracker(config, timer)
    frames = 0
    track_wall = 0.0
    for frame in read_frames(video):
        if frame.index >= max_frames:
            break
        d = dets[frame.index] if frame.index < len(dets) else Detections.empty()
        w = time.perf_counter()
        tracker.update(d, frame.index, frame.t_seconds, frame.image)
        track_wall += time.perf_counter() - w
        frames += 1
    points, _ = tracker.finish()
    row = {"frames": frames, "tracker_wall_ms_per_frame": round(1e3 * track_wall / frames, 2)}
    if timer is not None:
        row |= {
            "crops_per_frame": round(timer.crops / frames, 2),
            "embed_wall_ms_per_frame": round(1e3 * timer.wall / frames, 2),
            "embed_cpu_ms_per_frame": round(1e3 * timer.cpu / frames, 2),
            "embed_cpu_ms_per_crop": round(1e3 * timer.cpu / max(timer.crops, 1), 3),
        }
    if gt is not None:
        gt = gt.select(gt.frame <= frames)
        scores = evaluate_sequence(gt, rows_from_points(points))
        row |= {k: round(float(scores[k]), 4) for k in ("MOTA", "IDF1", "HOTA")} | {"IDSW": int(scores["IDSW"])}
    return row


def detector_cost(weights: Path, img_size: int, video: Path, n_frames: int = 48) -> dict:
    """The detector on the first ``n_frames`` frames, batches of 8 as the job runs it: ms per frame."""
    from app.detect.detector import load_detector

    images = [f.image for f, _ in zip(read_frames(video), range(n_frames))]
    detector = load_detector(weights, DetectorConfig(img_size=img_size))
    detector.detect(images[:8])
    w, c = time.perf_counter(), time.process_time()
    for start in range(0, len(images), 8):
        detector.detect(images[start : start + 8])
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    n = len(images)
    return {"detector": f"{weights.name} @ {img_size}", "threads": torch.get_num_threads(),
            "wall_ms_per_frame": round(1e3 * wall / n, 2), "cpu_ms_per_frame": round(1e3 * cpu / n, 2)}  # fmt: skip


def clips(args) -> dict:
    torch.manual_seed(0)
    nets = {kind: load_embedder(kind, path) for kind, path in DEMO_WEIGHTS.items() if path.is_file()}
    nets["resnet36 width 32 (random)"] = TorchEmbedder(ResNet36())
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        scene = render_scene(SceneSpec(duration_s=args.frames / 10.0, seed=DEMO_SEED), Path(tmp) / "demo")
        det_path = noisy_detections(scene.gt, Path(tmp) / "demo.det.txt", seed=DEMO_SEED)
        sequences = [("demo clip (synthetic, noisy gt)", scene.video, det_path, read_mot(scene.gt))]
        if REAL_CLIP.is_file():
            sequences.append(("saoyan test.mp4 (yolov5n dets)", REAL_CLIP, REAL_DETS, None))
        for label, video, det_file, gt in sequences:
            rows = read_mot(det_file)
            dets = detections_per_frame(rows, int(rows.frame.max()))
            table = [{"reid": "none", **track_clip(video, dets, None, TrackerConfig(), args.frames, gt)}]
            for name, embedder in nets.items():
                for skip in (False, True):
                    config = TrackerConfig().with_keys(**SKIP) if skip else TrackerConfig()
                    row = track_clip(video, dets, embedder, config, args.frames, gt)
                    table.append({"reid": name, "skipping": skip, **row})
                    print(label, table[-1], file=sys.stderr, flush=True)
            detectors = []
            demo_detector = args.detector or (DEMO_DETECTOR if DEMO_DETECTOR.is_file() else None)
            if "synthetic" in label and demo_detector is not None and Path(demo_detector).is_file():
                from app.detect.weights_file import read_weights

                detectors.append(detector_cost(Path(demo_detector), read_weights(Path(demo_detector)).img_size, video))
            if "synthetic" not in label and YOLOV5N.is_file():
                detectors.append(detector_cost(YOLOV5N, 640, video))
            out[label] = {"tracking": table, "detectors": detectors}
    return out


def demo(args) -> dict:
    """`traffic-job demo --detector noisy-gt` on a 30 s clip: without ReID, with the demo ResNet36, and with the
    embedder's previous settings (torch's two threads, NCHW input) for comparison."""
    from app.job.demo import run_demo

    rows = []
    for label, reid, legacy in (("none", "none", False), ("resnet36", "resnet36", False),
                                ("resnet36, previous settings", "resnet36", True)):  # fmt: skip
        defaults = TorchEmbedder.__init__.__defaults__
        if legacy:  # threads=None, channels_last=False: what the embedder did before
            TorchEmbedder.__init__.__defaults__ = defaults[:-2] + (None, False)
        try:
            with tempfile.TemporaryDirectory() as tmp:
                w, c = time.perf_counter(), time.process_time()
                result = run_demo(Path(tmp) / "demo", args.demo_duration, DEMO_SEED, "noisy-gt", reid, progress=False)
                wall, cpu = time.perf_counter() - w, time.process_time() - c
        finally:
            TorchEmbedder.__init__.__defaults__ = defaults
        t = result.tracking
        rows.append({"reid": label, "wall_s": round(wall, 1), "process_cpu_s": round(cpu, 1),
                     "IDF1": round(t["IDF1"], 4), "IDSW": t["IDSW"], "MOTA": round(t["MOTA"], 4)})  # fmt: skip
        print(rows[-1], file=sys.stderr, flush=True)
    with open("/proc/loadavg") as handle:
        load = handle.read().split()[0]
    return {"duration_s": args.demo_duration, "load_average": load, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="embedder threads for the default table")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--settings", action="store_true")
    parser.add_argument("--clips", action="store_true")
    parser.add_argument("--frames", type=int, default=300, help="--clips: frames of each clip")
    parser.add_argument("--detector", type=Path, help="--clips: demo detector checkpoint")
    parser.add_argument("--demo", action="store_true")
    parser.add_argument("--demo-duration", type=float, default=30.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    sections = [s for s in ("settings", "clips", "demo") if getattr(args, s)] or ["micro"]
    report = {s: globals()[s](args) for s in sections}
    if args.json:
        print(json.dumps(report, indent=1))
        return
    for section, result in report.items():
        print(f"== {section}")
        print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
