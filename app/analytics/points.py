"""Per-point views of :class:`~app.values.TrackPoints` that every event function needs.

The anchor is the point of a box that crosses lines and enters zones (SPEC 6: the bottom centre by default); the
track class is the track-level vote from :class:`~app.values.TrackSummary`, spread over the track's points, so a
class filter keeps or drops whole tracks, never single points.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from app.values import TrackPoints, TrackSummary

ANCHORS: dict[str, tuple[float, float]] = {
    "top_left": (0.0, 0.0),
    "top_center": (0.5, 0.0),
    "top_right": (1.0, 0.0),
    "center_left": (0.0, 0.5),
    "center": (0.5, 0.5),
    "center_right": (1.0, 0.5),
    "bottom_left": (0.0, 1.0),
    "bottom_center": (0.5, 1.0),
    "bottom_right": (1.0, 1.0),
}
"""Anchor name -> (fraction of the box width, fraction of the box height) from its top-left corner."""

TrackClasses = Mapping[int, int] | TrackSummary | np.ndarray
"""A class id per track: a ``{track_id: cls}`` mapping, a :class:`TrackSummary`, or a (K,) array aligned with
``np.unique(points.track_id)``. Tracks it does not name get ``-1`` (unknown)."""


def anchor_points(xyxy: np.ndarray, anchor: str = "bottom_center") -> np.ndarray:
    """The anchor point of each box.

    xyxy: (M, 4) boxes in pixels. Returns (M, 2) float64 ``(x, y)`` pixels.

    >>> anchor_points(np.array([[10, 20, 30, 60]]), "bottom_center").tolist()
    [[20.0, 60.0]]
    """
    try:
        fx, fy = ANCHORS[anchor]
    except KeyError:
        raise ValueError(f"unknown anchor {anchor!r} (expected one of {', '.join(ANCHORS)})") from None
    boxes = np.asarray(xyxy, np.float64).reshape(-1, 4)
    x = boxes[:, 0] + fx * (boxes[:, 2] - boxes[:, 0])
    y = boxes[:, 1] + fy * (boxes[:, 3] - boxes[:, 1])
    return np.stack([x, y], axis=1)


def point_track_classes(points: TrackPoints, track_cls: TrackClasses) -> np.ndarray:
    """The track-level class of every point's track: (M,) int64, ``-1`` where the track is not named."""
    tid = points.track_id
    if isinstance(track_cls, TrackSummary):
        ids, cls = np.asarray(track_cls.track_id, np.int64), np.asarray(track_cls.cls, np.int64)
    elif isinstance(track_cls, Mapping):
        ids = np.fromiter(track_cls.keys(), np.int64, len(track_cls))
        cls = np.fromiter(track_cls.values(), np.int64, len(track_cls))
    else:
        ids = np.unique(tid)
        cls = np.asarray(track_cls, np.int64).reshape(-1)
        if len(cls) != len(ids):
            raise ValueError(f"track_cls has {len(cls)} classes for {len(ids)} tracks")
    if len(ids) == 0:
        return np.full(len(tid), -1, np.int64)
    order = np.argsort(ids, kind="stable")
    ids, cls = ids[order], cls[order]
    pos = np.clip(np.searchsorted(ids, tid), 0, len(ids) - 1)
    return np.where(ids[pos] == tid, cls[pos], -1).astype(np.int64)


def class_mask(cls: np.ndarray, class_ids: tuple[int, ...] | None) -> np.ndarray:
    """Which points pass a zone's class filter (None: every class, unknown included). cls: (M,) -> (M,) bool."""
    if class_ids is None:
        return np.ones(len(cls), bool)
    return np.isin(cls, np.asarray(class_ids, np.int64))


def track_last_index(track_id: np.ndarray) -> np.ndarray:
    """For every point, the index of its track's last point. track_id: (M,) sorted by track -> (M,) int64."""
    m = len(track_id)
    if m == 0:
        return np.zeros(0, np.int64)
    is_last = np.r_[track_id[1:] != track_id[:-1], True]
    last = np.flatnonzero(is_last)
    counts = np.diff(np.r_[-1, last])
    return np.repeat(last, counts).astype(np.int64)


def track_first_index(track_id: np.ndarray) -> np.ndarray:
    """For every point, the index of its track's first point. track_id: (M,) sorted by track -> (M,) int64."""
    m = len(track_id)
    if m == 0:
        return np.zeros(0, np.int64)
    is_first = np.r_[True, track_id[1:] != track_id[:-1]]
    return np.maximum.accumulate(np.where(is_first, np.arange(m), 0)).astype(np.int64)
