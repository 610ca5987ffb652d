"""``traffic-job demo``: a synthetic clip with exact ground truth through the whole job, scored.

It renders a fresh clip with the project's scene generator, runs the real ``process`` job on it (detector,
tracker, DuckDB, analytics), then scores what landed in the database against the clip's ground truth:
MOTA/IDF1/HOTA of the stored tracks, and the line-count error per line, direction and class.

The bundled demo models know only synthetic scenes; real footage needs imported or trained weights.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any


from app.config import load_job
from app.evaluate.mot import evaluate_sequence
from app.motfile import read_mot, rows_from_points
from app.files import file_sha256
from app.pipeline import process_videos
from app.store.database import Database
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

DEMO_DETECTOR = Path(__file__).parent / "detect" / "weights" / "demo_yolov5n_aifi.pt"
DEMO_EMBEDDER = Path(__file__).parent / "reid" / "weights" / "demo_resnet36.pt"
DEMO_SEED = 2026
"""Seed of the demo clip; the bundled demo models were trained on other seeds."""


@dataclass(frozen=True)
class DemoResult:
    out_dir: Path
    database: Path
    detector: str
    tracking: dict[str, Any]
    counts_true: dict[str, dict[str, dict[str, int]]]
    counts_found: dict[str, dict[str, dict[str, int]]]
    count_error: float
    """Sum over lines, directions and classes of |found - true|, divided by the true total."""
    wall_s: float
    detection_ap50: float | None = None
    """Mean AP50 of the demo detector on every 5th frame of the clip (None when the tracker was fed noisy-gt)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "out_dir": str(self.out_dir),
            "database": str(self.database),
            "detector": self.detector,
            "tracking": self.tracking,
            "counts_true": self.counts_true,
            "counts_found": self.counts_found,
            "count_error": self.count_error,
            "wall_s": self.wall_s,
            "detection_ap50": self.detection_ap50,
        }


def count_error(truth: dict, found: dict) -> float:
    """Relative absolute line-count error over every line, direction and class of ``truth``."""
    total = errors = 0
    for line_id, by_direction in truth.items():
        for direction, by_class in by_direction.items():
            for cls, n in by_class.items():
                total += n
                errors += abs(found.get(line_id, {}).get(direction, {}).get(cls, 0) - n)
    return errors / total if total else 0.0


def run_demo(
    out_dir: Path,
    duration_s: float = 60.0,
    seed: int = DEMO_SEED,
    detector: str = "model",
    reid: str = "none",
    progress: bool = True,
    precision: str = "auto",
) -> DemoResult:
    """Render, process and score one synthetic clip under ``out_dir`` (replaced if it exists).

    detector: ``model`` runs the bundled demo detector; ``noisy-gt`` feeds the tracker the ground truth with
    10 % of boxes dropped and 2 px jitter (no neural network, for checking the tracker and analytics alone).
    reid: ``none`` or ``resnet36`` (the bundled demo embedder). precision: the detector's (DetectorConfig).
    """
    started = time.perf_counter()
    out_dir = Path(out_dir)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    scene = render_scene(
        SceneSpec(duration_s=duration_s, seed=seed), out_dir / "scene", camera="demo", start=datetime(2026, 12, 1, 7, 45)
    )
    zones_dir = out_dir / "zones"
    zones_dir.mkdir()
    shutil.copy(scene.zones, zones_dir / "demo.yaml")
    overrides: dict[str, dict[str, Any]] = {
        "output": {"database": str(out_dir / "traffic.duckdb"), "zones": str(zones_dir)},
        "video": {"sample_fps": "native"},
        "tracker": {"reid": reid, "reid_weights": str(DEMO_EMBEDDER) if reid != "none" else None},
    }
    if detector == "model":
        overrides["detector"] = {"weights": str(DEMO_DETECTOR), "precision": precision}  # at its own 256 px
    elif detector == "noisy-gt":
        detections = out_dir / "detections"
        noisy_detections(scene.gt, detections / f"{scene.video.stem}.txt", seed=seed)
        overrides["detector"] = {"detections_dir": str(detections)}
    else:
        raise ValueError(f"unknown demo detector {detector!r}")
    config = load_job(None, overrides)
    report = process_videos(config, [scene.video], ["traffic-job", "demo"], progress=progress, log=_stderr)
    if report.failed:
        raise RuntimeError(f"demo video failed: {report.outcomes[0].error}")
    db = Database(config.database)
    video_id = db.video_id_for(file_sha256(scene.video))
    tracking = evaluate_sequence(read_mot(scene.gt), rows_from_points(db.read_track_points(video_id)))
    truth = json.loads(scene.truth.read_text())["line_counts"]
    found = db.line_counts(video_id)
    return DemoResult(
        detection_ap50=_detection_ap50(scene.video, scene.gt, precision) if detector == "model" else None,
        out_dir=out_dir,
        database=config.database,
        detector=detector,
        tracking=tracking,
        counts_true=truth,
        counts_found=found,
        count_error=count_error(truth, found),
        wall_s=time.perf_counter() - started,
    )


def _detection_ap50(
    video: Path, gt_path: Path, precision: str = "auto", step: int = 5, min_visibility: float = 0.3
) -> float:
    """Mean AP50 of the demo detector against the clip's ground truth, on every ``step``-th frame.

    Vehicles less than ``min_visibility`` visible are left out of the ground truth, as in the demo model's
    training labels (app.train.synthetic).
    """
    from app.config import DetectorConfig
    from app.detect.detector import load_detector
    from app.evaluate.detection import GroundTruthBoxes, evaluate_detections
    from app.video.reader import read_frames
    from app import CLASS_NAMES

    detector = load_detector(DEMO_DETECTOR, DetectorConfig(conf_threshold=0.001, precision=precision))
    gt = read_mot(gt_path)
    gt = gt.select(gt.visibility >= min_visibility)
    predictions, truth = [], []
    for frame in read_frames(video):
        if frame.index % step:
            continue
        predictions.extend(detector.detect([frame.image]))
        mine = gt.frame == frame.index + 1
        truth.append(GroundTruthBoxes.from_arrays(gt.xyxy[mine], gt.cls[mine]))
    return evaluate_detections(predictions, truth, CLASS_NAMES)["mean"]["ap50"]


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


def format_demo(result: DemoResult) -> str:
    t = result.tracking
    lines = [
        f"demo clip processed into {result.database} ({result.wall_s:.1f} s, detector: {result.detector})",
        *([f"detection AP50 vs ground truth: {result.detection_ap50:.3f}"] if result.detection_ap50 is not None else []),
        f"tracking vs ground truth: MOTA {t['MOTA']:.3f}  IDF1 {t['IDF1']:.3f}  HOTA {t['HOTA']:.3f}  "
        f"IDSW {t['IDSW']}  Frag {t['Frag']}",
        f"{'line':<12} {'direction':<11} {'class':<6} {'true':>5} {'found':>6}",
    ]
    for line_id, by_direction in result.counts_true.items():
        for direction, by_class in by_direction.items():
            for cls, n in by_class.items():
                got = result.counts_found.get(line_id, {}).get(direction, {}).get(cls, 0)
                if n or got:
                    lines.append(f"{line_id:<12} {direction:<11} {cls:<6} {n:>5} {got:>6}")
    lines.append(f"line-count error: {100 * result.count_error:.1f} % of {_total(result.counts_true)} vehicles")
    return "\n".join(lines)


def _total(counts: dict) -> int:
    return sum(n for d in counts.values() for c in d.values() for n in c.values())
