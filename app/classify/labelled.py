"""The type classifier's data from a database: crops of the tracks a person labelled in ``traffic-job ui``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.classify.classifier import CROPS_PER_TRACK, TrackCrops, video_track_crops
from app.classify.crops import resolve_video
from app.store import labels as label_store
from app.store import results
from app.store.database import Database

Warn = Callable[[str], None]


def labelled_crops(
    database: Path,
    videos_dir: Path | None,
    size: int,
    classes: tuple[str, ...] | None = None,
    per_track: int = CROPS_PER_TRACK,
    warn: Warn = lambda message: None,
    margin: float = 0.0,
) -> tuple[TrackCrops, list[str]]:
    """Crops of every labelled track (labels ``classes``, default every trainable label) and their labels;
    margin: context around each box (share of its size, each side).

    Videos whose file cannot be found (see :func:`resolve_video`) are left out with a ``warn``.
    """
    db = Database(database, read_only=True)
    db.check_schema()
    with db.transaction() as connection:
        rows = label_store.labelled_tracks(connection, classes or label_store.TRAINABLE_LABELS)
        videos = label_store.video_rows(connection, sorted({r["video_id"] for r in rows}))
    label_of = {(r["video_id"], r["track_id"]): r["label"] for r in rows}
    parts = []
    for video in videos:
        path = resolve_video(video["path"], video["size_bytes"], videos_dir)
        wanted = np.array([t for v, t in label_of if v == video["video_id"]], np.int64)
        if path is None:
            warn(
                f"video {video['video_id']} ({video['path']}) not found; its {len(wanted)} labelled tracks are left out"
            )
            continue
        points = db.run(results.read_track_points, video["video_id"])
        parts.append(
            video_track_crops(
                path, video["video_id"], points, (video["width"], video["height"]), size, per_track, wanted, margin
            )
        )
    crops = TrackCrops.concatenate(parts, size)
    return crops, [label_of[key] for key in crops.keys]
