"""Tiny track-point builders for the analytics tests: tracks given by their anchor (bottom-centre) positions."""

from __future__ import annotations

import numpy as np

from app.values import TrackPoints, TrackSummary

BOX_W, BOX_H = 20.0, 30.0


def track_points(
    tracks: dict[int, list | np.ndarray],
    fps: float = 10.0,
    t0: dict[int, float] | None = None,
    times: dict[int, list | np.ndarray] | None = None,
    cls: dict[int, list] | None = None,
) -> TrackPoints:
    """Points whose bottom-centre anchors follow ``tracks[track_id]`` (K, 2), one frame apart at ``fps``.

    t0: start time per track (default 0). times: explicit times per track (overrides fps/t0; frames follow them).
    cls: per-point class ids (default 0).
    """
    parts = []
    for tid, xy in tracks.items():
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        if times is not None and tid in times:
            t = np.asarray(times[tid], np.float64)
        else:
            t = (t0 or {}).get(tid, 0.0) + np.arange(len(xy)) / fps
        frame = np.rint(t * fps).astype(np.int64)
        boxes = np.stack([xy[:, 0] - BOX_W / 2, xy[:, 1] - BOX_H, xy[:, 0] + BOX_W / 2, xy[:, 1]], axis=1)
        point_cls = np.asarray((cls or {}).get(tid, [0] * len(xy)), np.int64)
        parts.append(
            TrackPoints(
                np.full(len(xy), tid, np.int64),
                frame,
                t,
                boxes.astype(np.float32),
                np.full(len(xy), 0.9, np.float32),
                point_cls,
            )
        )
    return TrackPoints.concatenate(parts)


def summary(points: TrackPoints, classes: dict[int, int] | None = None, only: list[int] | None = None) -> TrackSummary:
    """A TrackSummary of ``points`` (of the tracks ``only``, default all) with the given class per track (default
    0, car)."""
    ids, first, counts = np.unique(points.track_id, return_index=True, return_counts=True)
    if only is not None:
        keep = np.isin(ids, only)
        ids, first, counts = ids[keep], first[keep], counts[keep]
    last = first + counts - 1
    cls = np.array([(classes or {}).get(int(i), 0) for i in ids], np.int64)
    return TrackSummary(
        ids,
        cls,
        points.frame[first],
        points.frame[last],
        points.t_seconds[first],
        points.t_seconds[last],
        counts.astype(np.int64),
        np.full(len(ids), 0.9, np.float32),
    )


def line_path(start, end, n: int) -> np.ndarray:
    """n points evenly from start to end (both included): (n, 2)."""
    return np.linspace(np.asarray(start, float), np.asarray(end, float), n)
