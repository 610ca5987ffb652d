"""Zone visits and dwell times: when each track entered and left each dwell polygon (SPEC 6).

A track is inside a polygon at a point when its anchor lies inside the polygon or on its edge. A visit runs from
the first to the last of a series of inside points. Between two consecutive inside points of a track there is a
*gap* when they are further apart than the sampling interval: the track was outside, or not seen, in between. A
gap of at most ``dropout_s`` is bridged; a longer one ends the visit, and the next inside point starts another.
Precisely, the points are one visit when ``t_b - t_a <= dropout_s + 1.5 * step``, where ``step`` is the sampling
interval (the median time between consecutive points of the video's tracks) and the half step is slack for
timing jitter; so ``dropout_s = 0`` still keeps consecutive inside samples together and splits at the first
sample outside.

A visit whose last inside point is the track's last point, with that point within ``dropout_s`` (plus the same
slack) of the end of the video, is *truncated*: the vehicle was still inside when the video ended, so its
``dwell_s`` is a lower bound. It is reported, not dropped. A track lost inside a zone long before the video ends
closes its visit normally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.analytics.points import TrackClasses, anchor_points, class_mask, point_track_classes, track_last_index
from app.analytics.zones import Polygon
from app.values import TrackPoints


@dataclass(frozen=True)
class ZoneVisits:
    """Visits of tracks to dwell zones, sorted by enter time. V visits, parallel arrays.

    track_id: (V,) int64. zone_id: (V,) object (str). enter_t, exit_t: (V,) float64 seconds since the start of the
    video, times of the first and last inside points. dwell_s: (V,) float64 ``exit_t - enter_t``.
    truncated: (V,) bool, still inside at the end of the video. cls: (V,) int64 the track's class.
    """

    track_id: np.ndarray
    zone_id: np.ndarray
    enter_t: np.ndarray
    exit_t: np.ndarray
    dwell_s: np.ndarray
    truncated: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def empty(cls) -> ZoneVisits:
        f = np.zeros(0, np.float64)
        return cls(np.zeros(0, np.int64), np.zeros(0, object), f, f, f, np.zeros(0, bool), np.zeros(0, np.int64))


def zone_visits(
    points: TrackPoints,
    track_cls: TrackClasses,
    polygons: list[Polygon] | tuple[Polygon, ...],
    anchor: str = "bottom_center",
    dropout_s: float = 2.0,
    video_end_s: float = np.inf,
) -> ZoneVisits:
    """Visits of every track to every polygon with the ``dwell`` role (see the module docstring for the rules).

    track_cls: each track's class, the class a polygon's ``classes`` filter applies to. dropout_s: longest gap in
    seconds between two inside points still bridged. video_end_s: time of the end of the video in seconds (the
    default, infinity, never truncates).
    """
    xy = anchor_points(points.xyxy, anchor)
    cls = point_track_classes(points, track_cls)
    track_last = track_last_index(points.track_id)
    tolerance = dropout_s + 1.5 * sampling_interval(points)
    parts = []
    for polygon in polygons:
        if "dwell" not in polygon.roles:
            continue
        inside = np.flatnonzero(class_mask(cls, polygon.class_ids) & polygon.contains(xy))
        if len(inside) == 0:
            continue
        t = points.t_seconds[inside]
        track = points.track_id[inside]
        opens = np.r_[True, (track[1:] != track[:-1]) | (np.diff(t) > tolerance)]
        first = np.flatnonzero(opens)
        last = np.r_[first[1:] - 1, len(inside) - 1]
        last_point = inside[last]
        truncated = (track_last[last_point] == last_point) & (video_end_s - points.t_seconds[last_point] <= tolerance)
        parts.append(
            (
                track[first],
                np.full(len(first), polygon.id, object),
                t[first],
                t[last],
                t[last] - t[first],
                truncated,
                cls[inside[first]],
            )
        )
    if not parts:
        return ZoneVisits.empty()
    columns = [np.concatenate(c) for c in zip(*parts)]
    order = np.lexsort((columns[0], columns[2]))
    return ZoneVisits(*(c[order] for c in columns))


def sampling_interval(points: TrackPoints) -> float:
    """The median time in seconds between consecutive points of a track (0.0 without any two such points)."""
    same_track = points.track_id[1:] == points.track_id[:-1]
    steps = np.diff(points.t_seconds)[same_track]
    return float(np.median(steps)) if len(steps) else 0.0
