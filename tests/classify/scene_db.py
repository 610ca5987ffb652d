"""A processed synthetic scene as a COCO detector would leave it (vans stored as cars), with each stored track's
true class, for the classifier and UI tests and the van benchmark."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from app import CLASS_NAMES
from app.common.boxes import box_iou
from app.common.motfile import read_mot, write_mot
from app.config import load_job
from app.job.driver import process_videos
from app.store.database import Database
from app.store.labels import video_rows
from app.store.results import read_track_points
from app.video.scene import SceneSpec
from app.video.synthetic import DEFAULT_START, noisy_detections, render_scene

VAN, CAR = CLASS_NAMES.index("van"), CLASS_NAMES.index("car")


@dataclass(frozen=True)
class SceneDatabase:
    """database, zones folder (``synth.yaml``), the video, its det folder, and the true class name of every
    stored track of the video (video_id -> {track_id: name}), from a majority of IoU > 0.5 matches."""

    database: Path
    zones_dir: Path
    video: Path
    detections_dir: Path
    truth: dict[int, dict[int, str]]


def coco_like_detections(gt: Path, out: Path, seed: int, van_as: int = CAR) -> Path:
    """Noisy detections of the ground truth with every van called a car (COCO has no van class), or ``van_as``."""
    noisy_detections(gt, out, drop=0.05, jitter_px=1.0, seed=seed)
    rows = read_mot(out)
    write_mot(out, rows.frame, rows.ids, rows.xyxy, rows.score, np.where(rows.cls == VAN, van_as, rows.cls))
    return out


def track_truth(points, gt_path: Path) -> dict[int, str]:
    """Stored track id -> the class of the ground-truth vehicle its boxes overlap most often (IoU > 0.5)."""
    gt = read_mot(gt_path)
    truth = {}
    for track_id in np.unique(points.track_id):
        rows = np.flatnonzero(points.track_id == track_id)[::3]
        votes = []
        for frame, box in zip(points.frame[rows], points.xyxy[rows]):
            same = np.flatnonzero(gt.frame - 1 == frame)
            if len(same):
                iou = box_iou(box[None], gt.xyxy[same])[0]
                if iou.max() > 0.5:
                    votes.append(int(gt.cls[same[iou.argmax()]]))
        if votes:
            truth[int(track_id)] = CLASS_NAMES[int(np.bincount(votes).argmax())]
    return truth


def scene_database(
    out: Path,
    duration_s: float,
    seed: int,
    class_mix=(0.5, 0.0, 0.0, 0.5),
    arrivals_per_min: float = 50.0,
    database: Path | None = None,
    camera: str = "synth",
    start: datetime = DEFAULT_START,
    van_as: int = CAR,
) -> SceneDatabase:
    """Render a scene into ``out``, process it from COCO-like detections (vans called ``van_as``) into
    ``database`` (default ``out/traffic.duckdb``), and match its stored tracks to the ground truth."""
    spec = SceneSpec(duration_s=duration_s, seed=seed, class_mix=class_mix, arrivals_per_min=arrivals_per_min)
    files = render_scene(spec, out / "clip", camera=camera, start=start)
    detections_dir = out / "det"
    coco_like_detections(files.gt, detections_dir / f"{files.video.stem}.txt", seed, van_as)
    zones_dir = out / "zones"
    zones_dir.mkdir(exist_ok=True)
    shutil.copy(files.zones, zones_dir / f"{camera}.yaml")
    database = database or out / "traffic.duckdb"
    overrides = {
        "output": {"database": str(database), "zones": str(zones_dir)},
        "detector": {"detections_dir": str(detections_dir)},
    }
    report = process_videos(load_job(None, overrides), [files.video], ["test"], progress=False, log=lambda m: None)
    assert report.count("done") == 1, report
    db = Database(database)
    video_id = next(v["video_id"] for v in db.run(video_rows) if Path(v["path"]).name == files.video.name)
    truth = {video_id: track_truth(db.run(read_track_points, video_id), files.gt)}
    return SceneDatabase(database, zones_dir, files.video, detections_dir, truth)
