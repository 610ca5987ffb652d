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
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from app.common.files import file_sha256
from app.common.motfile import read_mot, rows_from_points
from app.config import load_job
from app.errors import ConfigError
from app.evaluate.mot import evaluate_sequence
from app.job.driver import process_videos
from app.store import queries, results
from app.store.database import Database
from app.values import video_id_for
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

DEMO_DETECTOR = Path(__file__).parents[1] / "detect" / "weights" / "demo_yolov5n_aifi.pt"
DEMO_EMBEDDER = Path(__file__).parents[1] / "reid" / "weights" / "demo_resnet36.pt"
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
    movements_true: dict[str, dict[str, int]] = field(default_factory=dict)
    movements_found: dict[str, dict[str, int]] = field(default_factory=dict)
    movement_error: float = 0.0
    """Sum over origin-destination pairs of |found - true|, divided by the true total."""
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
            "movements_true": self.movements_true,
            "movements_found": self.movements_found,
            "movement_error": self.movement_error,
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


def movement_error(truth: dict[str, dict[str, int]], found: dict[str, dict[str, int]]) -> float:
    """Relative absolute error of the turning movements over every origin-destination pair either holds."""
    pairs = {(o, d) for counts in (truth, found) for o, by_destination in counts.items() for d in by_destination}
    errors = sum(abs(found.get(o, {}).get(d, 0) - truth.get(o, {}).get(d, 0)) for o, d in pairs)
    total = sum(n for by_destination in truth.values() for n in by_destination.values())
    return errors / total if total else 0.0


MARKER = ".traffic-job-demo"
"""File the demo leaves in its folder: a folder with it is the demo's own, which a new demo may replace."""


def _replace_own_folder(out_dir: Path) -> None:
    """Make ``out_dir`` an empty folder of the demo's: new, empty, or an earlier demo's (emptied); any other
    folder is refused (ConfigError), so ``--out`` naming a folder of one's own never deletes it."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out: {out_dir} is a file, expected a folder for the demo")
    if out_dir.is_dir() and any(out_dir.iterdir()):
        if not (out_dir / MARKER).is_file():
            raise ConfigError(f"--out: {out_dir} is not empty and was not made by the demo; give a new or empty folder")
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / MARKER).write_text("made by traffic-job demo; the next demo with this --out replaces this folder\n")


def run_demo(
    out_dir: Path,
    duration_s: float = 60.0,
    seed: int = DEMO_SEED,
    detector: str = "model",
    reid: str = "none",
    progress: bool = True,
    precision: str = "auto",
    preset: str = "counting",
) -> DemoResult:
    """Render, process and score one synthetic clip under ``out_dir`` (new or empty, or an earlier demo's,
    which it replaces; any other folder is refused with ConfigError).

    detector: ``model`` runs the bundled demo detector; ``noisy-gt`` feeds the tracker the ground truth with
    10 % of boxes dropped and 2 px jitter (no neural network, for checking the tracker and analytics alone).
    reid: ``none`` or ``resnet36`` (the bundled demo embedder). precision: the detector's (DetectorConfig).
    preset: the tracker preset (``counting``, the job's default, or ``paper``).
    With ``progress``, each step says on stderr when it starts (scoring and counting take a while on a busy
    machine, with no bar of their own).
    """
    out_dir = Path(out_dir)
    _replace_own_folder(out_dir)
    started = time.perf_counter()
    step = _Steps(progress, started)
    step(f"rendering a {duration_s:.0f} s synthetic clip (seed {seed})")
    scene = render_scene(
        SceneSpec(duration_s=duration_s, seed=seed),
        out_dir / "scene",
        camera="demo",
        start=datetime(2026, 12, 1, 7, 45),
    )
    zones_dir = out_dir / "zones"
    zones_dir.mkdir()
    shutil.copy(scene.zones, zones_dir / "demo.yaml")
    overrides: dict[str, dict[str, Any]] = {
        "output": {"database": str(out_dir / "traffic.duckdb"), "zones": str(zones_dir)},
        "video": {"sample_fps": None},
        "tracker": {"preset": preset, "reid": reid, "reid_weights": str(DEMO_EMBEDDER) if reid != "none" else None},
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
    step("processing it with the job: decode, detect, track, store, analytics")
    report = process_videos(config, [scene.video], ["traffic-job", "demo"], progress=progress, log=_stderr)
    if report.failed:
        raise RuntimeError(f"demo video failed: {report.outcomes[0].error}")
    db = Database(config.database)
    video_id = video_id_for(file_sha256(scene.video))
    step("scoring the stored tracks against the ground truth (MOTA, IDF1, HOTA)")
    tracking = evaluate_sequence(read_mot(scene.gt), rows_from_points(db.run(results.read_track_points, video_id)))
    step("counting line crossings in the database against the true counts")
    scene_truth = json.loads(scene.truth.read_text())
    truth = scene_truth["line_counts"]
    found = db.run(queries.line_counts, video_id)
    movements_true = scene_truth["od_matrix"]
    movements_found = db.run(queries.movement_counts, video_id)
    ap50 = None
    if detector == "model":
        step("scoring the detector on every 5th frame (AP50)")
        ap50 = _detection_ap50(scene.video, scene.gt, precision)
    step("done")
    return DemoResult(
        detection_ap50=ap50,
        out_dir=out_dir,
        database=config.database,
        detector=detector,
        tracking=tracking,
        counts_true=truth,
        counts_found=found,
        count_error=count_error(truth, found),
        movements_true=movements_true,
        movements_found=movements_found,
        movement_error=movement_error(movements_true, movements_found),
        wall_s=time.perf_counter() - started,
    )


def _detection_ap50(
    video: Path, gt_path: Path, precision: str = "auto", step: int = 5, min_visibility: float = 0.3
) -> float:
    """Mean AP50 of the demo detector against the clip's ground truth, on every ``step``-th frame.

    Vehicles less than ``min_visibility`` visible are left out of the ground truth, as in the demo model's
    training labels (app.train.synthetic).
    """
    from app import CLASS_NAMES
    from app.config import DetectorConfig
    from app.detect.detector import load_detector
    from app.evaluate.detection import GroundTruthBoxes, evaluate_detections
    from app.video.reader import read_frames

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


class _Steps:
    """Announces each demo step on stderr as it starts, with the seconds since the demo began."""

    def __init__(self, enabled: bool, started: float) -> None:
        self.enabled = enabled
        self.started = started

    def __call__(self, what: str) -> None:
        if self.enabled:
            _stderr(f"demo [{time.perf_counter() - self.started:5.1f} s] {what}")


def format_demo(result: DemoResult) -> str:
    t = result.tracking
    lines = [
        f"demo clip processed into {result.database} ({result.wall_s:.1f} s, detector: {result.detector})",
        *(
            [f"detection AP50 vs ground truth: {result.detection_ap50:.3f}"]
            if result.detection_ap50 is not None
            else []
        ),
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
    lines.append(f"line-count error: {100 * result.count_error:.1f} % of {_total(result.counts_true)} true crossings")
    pairs = sorted({(o, d) for m in (result.movements_true, result.movements_found) for o in m for d in m[o]})
    if pairs:
        lines.append(f"{'from':<12} {'to':<11} {'':<6} {'true':>5} {'found':>6}")
        for origin, destination in pairs:
            n = result.movements_true.get(origin, {}).get(destination, 0)
            got = result.movements_found.get(origin, {}).get(destination, 0)
            lines.append(f"{origin:<12} {destination:<11} {'':<6} {n:>5} {got:>6}")
        true_total = sum(n for d in result.movements_true.values() for n in d.values())
        lines.append(f"turning-movement error: {100 * result.movement_error:.1f} % of {true_total} true movements")
    return "\n".join(lines)


def _total(counts: dict) -> int:
    return sum(n for d in counts.values() for c in d.values() for n in c.values())
