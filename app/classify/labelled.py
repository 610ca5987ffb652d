"""The type classifier's data: crops of the tracks a person labelled in ``traffic-job ui``.

The caller reads the labels, the videos' rows and their track points from the store
(:func:`app.store.labels.labelled_tracks`, :func:`app.store.labels.video_rows`,
:func:`app.store.results.read_track_points`) and passes them in; this module opens no database.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.classify.classifier import CROPS_PER_TRACK, TrackCrops, video_track_crops
from app.classify.crops import resolve_video
from app.values import TrackPoints

Warn = Callable[[str], None]


def labelled_crops(
    labels: Mapping[tuple[int, int], str],
    videos: Sequence[Mapping[str, Any]],
    track_points: Callable[[int], TrackPoints],
    videos_dir: Path | None,
    size: int,
    per_track: int = CROPS_PER_TRACK,
    warn: Warn = lambda message: None,
    margin: float = 0.0,
) -> tuple[TrackCrops, list[str]]:
    """Crops of every labelled track and their labels, in the order of ``videos``.

    labels: ``(video_id, track_id) -> label`` of the tracks to cut; videos: their videos' rows (``video_id``,
    ``path``, ``size_bytes``, ``width``, ``height``); track_points: a video's stored points by its id, asked only
    for the videos whose file is found; margin: context around each box (share of its size, each side).

    Videos whose file cannot be found (see :func:`resolve_video`) are left out with a ``warn``.
    """
    parts = []
    for video in videos:
        path = resolve_video(video["path"], video["size_bytes"], videos_dir)
        wanted = np.array([t for v, t in labels if v == video["video_id"]], np.int64)
        if path is None:
            warn(
                f"video {video['video_id']} ({video['path']}) not found; its {len(wanted)} labelled tracks are left out"
            )
            continue
        points = track_points(video["video_id"])
        parts.append(
            video_track_crops(
                path, video["video_id"], points, (video["width"], video["height"]), size, per_track, wanted, margin
            )
        )
    crops = TrackCrops.concatenate(parts, size)
    return crops, [labels[key] for key in crops.keys]
