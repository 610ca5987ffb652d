"""``traffic-job classify apply``: re-class the stored tracks by the type classifier, without re-detection.

For each done video it cuts crops of every stored track from its video, sets ``tracks.class`` where the
classifier's vote is sure (:meth:`app.classify.classifier.TypeClassifier.decide`), and recomputes the video's
events from the stored points with the camera's zones (:func:`app.job.analyze.reanalyse_video`), so line
crossings, zone visits and movements (and the flow views over them) carry the new classes. A video's classes are
written in one transaction and its events in the next; if the run is cut off between the two, ``traffic-job
analyze`` (or applying again) brings the events in line.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from app import STORED_CLASS_NAMES, UNKNOWN_CLASS
from app.analytics.zones import find_camera_zones
from app.classify.classifier import TypeClassifier
from app.classify.crops import resolve_video
from app.config import AnalyticsConfig
from app.job.analyze import reanalyse_video
from app.store import labels as label_store
from app.store import queries, results
from app.store.database import Database


def _class_name(cls: int) -> str:
    return STORED_CLASS_NAMES[cls] if 0 <= cls < len(STORED_CLASS_NAMES) else UNKNOWN_CLASS


@dataclass(frozen=True)
class AppliedVideo:
    """video_id, path; status ``done`` or ``skipped`` (why in ``reason``); before/after: tracks per class;
    changed: tracks whose class changed."""

    video_id: int
    path: str
    status: str
    before: dict[str, int]
    after: dict[str, int]
    changed: int = 0
    reason: str = ""


def apply_classifier(
    database: Path,
    classifier: TypeClassifier,
    videos_dir: Path | None,
    zones_dir: Path,
    analytics: AnalyticsConfig,
    min_confidence: float,
    camera: str | None = None,
    on_video: Callable[[AppliedVideo], None] = lambda video: None,
) -> list[AppliedVideo]:
    """Re-class the stored tracks of every done video (of ``camera``, or all) and recompute their events.

    A video whose file is missing, or whose camera has no zones file (its events could not be recomputed), is
    skipped and left as it was. Where the classifier is unsure a track keeps its stored class (the detector's
    vote, or an earlier apply's class).
    """
    db = Database(database)
    db.ensure_schema()
    with db.transaction() as connection:
        videos = [v for v in label_store.video_rows(connection) if camera is None or v["camera_id"] == camera]
    out = []
    for video in videos:
        video_id = video["video_id"]
        path = resolve_video(video["path"], video["size_bytes"], videos_dir)
        zones = find_camera_zones(zones_dir, video["camera_id"])
        stored = db.run(results.read_track_summary, video_id)
        before = Counter(_class_name(int(c)) for c in stored.cls)
        reason = "video file not found" if path is None else "" if zones is not None else "camera has no zones file"
        if not reason and db.run(queries.stored_video, video_id)["points_pruned_at"] is not None:
            reason = "its track points were deleted by `db prune`"
        if reason:
            applied = AppliedVideo(video_id, video["path"], "skipped", dict(before), dict(before), 0, reason)
        else:
            points = db.run(results.read_track_points, video_id)
            frame_size = (video["width"], video["height"])
            cls = classifier.classify_video(path, video_id, points, stored, frame_size, min_confidence)
            changed = cls != stored.cls
            new_classes = {int(t): _class_name(int(c)) for t, c in zip(stored.track_id[changed], cls[changed])}
            with db.transaction() as connection:
                label_store.set_track_classes(connection, video_id, new_classes)
            reanalyse_video(db, video_id, zones, analytics)
            after = Counter(_class_name(int(c)) for c in cls)
            applied = AppliedVideo(video_id, video["path"], "done", dict(before), dict(after), int(changed.sum()))
        on_video(applied)
        out.append(applied)
    return out
