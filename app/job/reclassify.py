"""``traffic-job classify apply``: re-class the stored tracks by the type classifier, without re-detection.

For each done video it cuts crops of every stored track from its video, sets ``tracks.class`` where the
classifier's vote is sure (:meth:`app.classify.classifier.TypeClassifier.decide`), and recomputes the video's
events from the stored points with the camera's zones (:func:`app.job.reanalysis.reanalyse_in`), so line
crossings, zone visits and movements (and the flow views over them) carry the new classes. A video's classes and
its events are written in one transaction: a reader, or a kill, never sees one without the other.

The crops are classified outside any transaction (seconds per video), so another run may re-detect the video
meanwhile; its tracks are then new ones, which may reuse the old track ids. The write therefore checks, in its
transaction, that the video's tracks are still those that were classified (same ``run_id`` and ``processed_at``,
still ``done``); when they are not, the video is classified again from its new tracks, up to
:data:`ATTEMPTS` times, and is otherwise skipped unchanged with the reason.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from app import STORED_CLASS_NAMES, TRAINABLE_LABELS, UNKNOWN_CLASS
from app.camera_file import find_camera_zones
from app.classify.classifier import TypeClassifier
from app.classify.crops import resolve_video
from app.config import AnalyticsConfig
from app.job.lifecycle import VideoOutcome
from app.job.reanalysis import reanalyse_in, video_from_row
from app.store import labels as label_store
from app.store import queries, report_queries, results
from app.store.database import Database
from app.values import TrackPoints, TrackSummary, Video, VideoStatus

ATTEMPTS = 3
"""Times a video is classified when its tracks keep changing under ``classify apply`` before it is skipped."""


LABELS_THAT_ARE_CLASSES = tuple(label for label in TRAINABLE_LABELS if label in STORED_CLASS_NAMES)
"""Labels a track is counted as once a person gave them (``other`` is none of the counted classes)."""


def _tracks_stamp(video: dict | None) -> tuple | None:
    """What changes whenever a video's tracks are stored anew (None: the video is gone or not done)."""
    if video is None or video["status"] != VideoStatus.DONE:
        return None
    return video["model_sha256"], video["config_hash"], video["run_id"], video["processed_at"]


def _class_name(cls: int) -> str:
    return STORED_CLASS_NAMES[cls] if 0 <= cls < len(STORED_CLASS_NAMES) else UNKNOWN_CLASS


def apply_classifier(
    database: Path,
    classifier: TypeClassifier,
    videos_dir: Path | None,
    zones_dir: Path,
    analytics: AnalyticsConfig,
    min_confidence: float,
    camera: str | None = None,
    on_video: Callable[[VideoOutcome], None] = lambda video: None,
) -> list[VideoOutcome]:
    """Re-class the stored tracks of every done video (of ``camera``, or all) and recompute their events.

    Each outcome is ``DONE`` or ``SKIPPED`` (why in ``error``), with the tracks per class before and after and
    how many tracks changed class.

    A video whose file is missing, or whose camera has no zones file (its events could not be recomputed), is
    skipped and left as it was. Where the classifier is unsure a track gets the detector's class back (its vote
    over the track's stored detections), whatever an earlier apply made of it. A track a person labelled car,
    van, truck or bus gets that class.
    """
    db = Database(database)
    db.ensure_schema()
    with db.transaction() as connection:
        report_queries.check_camera(connection, camera)
        videos = [v for v in label_store.video_rows(connection) if camera is None or v["camera_id"] == camera]
    out = []
    for video in videos:
        applied = _apply_video(db, video, classifier, videos_dir, zones_dir, analytics, min_confidence)
        on_video(applied)
        out.append(applied)
    return out


def _apply_video(
    db: Database,
    video: dict,
    classifier: TypeClassifier,
    videos_dir: Path | None,
    zones_dir: Path,
    analytics: AnalyticsConfig,
    min_confidence: float,
) -> VideoOutcome:
    """Classify one video's stored tracks and write their classes and its events in one transaction, checking
    there that the tracks classified are still the stored ones (else classify again, see the module docstring)."""
    video_id = video["video_id"]
    stored_as = video_from_row(video)
    path = resolve_video(video["path"], video["size_bytes"], videos_dir)
    zones = find_camera_zones(zones_dir, video["camera_id"])
    for _ in range(ATTEMPTS):
        with db.transaction() as connection:
            stored_video = queries.stored_video(connection, video_id)
            stamp = _tracks_stamp(stored_video)
            stored = results.read_track_summary(connection, video_id)
            points = results.read_track_points(connection, video_id) if path is not None and zones is not None else None
            labelled = label_store.labelled_tracks(connection, LABELS_THAT_ARE_CLASSES, video_id)
        before = Counter(_class_name(int(c)) for c in stored.cls)
        if stamp is None or stored_video is None:
            return _skipped(stored_as, before, "no longer done (being processed again)")
        reason = "video file not found" if path is None else "" if zones is not None else "camera has no zones file"
        if not reason and stored_video["points_pruned_at"] is not None:
            reason = "its track points were deleted by `db prune`"
        if reason:
            return _skipped(stored_as, before, reason)
        assert path is not None and points is not None, "with no reason to skip, the file and its zones were found"
        frame_size = (video["width"], video["height"])
        detector_votes = _detector_votes(stored, points)
        cls = classifier.classify_video(path, video_id, points, detector_votes, frame_size, min_confidence)
        for row in labelled:  # a person's word wins, on the tracks the classifier learnt from and on the others
            cls[np.searchsorted(stored.track_id, row["track_id"])] = STORED_CLASS_NAMES.index(row["label"])
        changed = cls != stored.cls
        new_classes = {int(t): _class_name(int(c)) for t, c in zip(stored.track_id[changed], cls[changed])}
        with db.transaction() as connection:
            if _tracks_stamp(queries.stored_video(connection, video_id)) != stamp:
                continue  # re-detected meanwhile: these classes belong to tracks that are gone
            label_store.set_track_classes(connection, video_id, new_classes)
            label_store.set_training_tracks(connection, video_id, classifier.trained_tracks)
            reanalyse_in(connection, video_id, zones, analytics)
        after = Counter(_class_name(int(c)) for c in cls)
        return VideoOutcome(
            stored_as,
            VideoStatus.DONE,
            classes_before=dict(before),
            classes_after=dict(after),
            changed=int(changed.sum()),
        )
    return _skipped(
        stored_as, before, f"its tracks changed while it was classified, {ATTEMPTS} times (re-detected by another run)"
    )


def _detector_votes(stored: TrackSummary, points: TrackPoints) -> TrackSummary:
    """``stored`` with each track's class put back to the detector's vote over its points (as the job stored it
    before any classifier), so that where this classifier is unsure a track keeps the detector's class, not an
    earlier apply's: a retrained model can then undo an earlier model's mistakes."""
    votes = TrackSummary.from_points(points)
    cls = stored.cls.copy()
    # a track stored unknown has the detector's class already (no classifier gives -1): left as it is, since
    # without the refinement the tracker's own vote counts the det file's -1 rows, which this one leaves out
    known = np.isin(stored.track_id, votes.track_id) & (stored.cls >= 0)
    cls[known] = votes.cls[np.searchsorted(votes.track_id, stored.track_id[known])]
    return replace(stored, cls=cls)


def _skipped(video: Video, before: Counter[str], reason: str) -> VideoOutcome:
    """A video left as it was, with its tracks per class and why."""
    return VideoOutcome(video, VideoStatus.SKIPPED, reason, classes_before=dict(before), classes_after=dict(before))
