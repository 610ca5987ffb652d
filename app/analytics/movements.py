"""Turning movements: from the first origin zone to the last destination zone of each track (SPEC 6).

Rule. A track's origin is the first polygon with the ``origin`` role its anchor is inside (earliest point; polygons
overlapping at that point: the first in the camera file). Its destination is the last polygon with the
``destination`` role it is inside (latest point, same tie rule). The track makes a movement when its last
destination point comes after its first origin point. Origin and destination may be the same zone only when the
track left that zone in between, by more than ``min_outside_px`` (a U-turn: out of an approach and back into it; a
pixel of box jitter across the zone's edge is no U-turn); a vehicle that never leaves a zone
with both roles, such as one parked in a car park, makes no movement. A track that touches no origin or no
destination makes none either. ``start_t`` is the time of the first origin point, ``end_t`` of the last
destination point.

Entering past the origin (``entry_lookback_s`` > 0, the entry rule of :mod:`app.analytics.crossings` applied to
origin zones). A vehicle hidden by another as it comes out of an approach is first tracked just past the approach's
zone: it came from there all the same. A track whose first point is in no origin zone, that starts at least
``entry_lookback_s`` into the video and has a second point within its first second takes as its origin the first
origin zone its start passes through when carried back along its initial velocity by ``entry_lookback_s`` (tested
at :data:`LOOKBACK_SAMPLES` points of that step, the earliest first); ``start_t`` is then its first point's time. A
track that starts with the video is not carried back (the vehicle may have been in view all along).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from app.analytics.crossings import entry_steps
from app.analytics.points import TrackClasses, anchor_points, class_mask, point_track_classes
from app.analytics.zones import Polygon
from app.values import TrackPoints

LOOKBACK_SAMPLES = 8
"""Points of the carried-back step of a track's start at which the origin zones are tested."""


@dataclass(frozen=True)
class Movements:
    """One row per track that made a movement, sorted by track. N movements, parallel arrays.

    track_id: (N,) int64. from_zone, to_zone: (N,) object (str) polygon ids. start_t, end_t: (N,) float64 seconds
    since the start of the video (first origin point, last destination point). cls: (N,) int64 the track's class.
    """

    track_id: np.ndarray
    from_zone: np.ndarray
    to_zone: np.ndarray
    start_t: np.ndarray
    end_t: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def empty(cls) -> Movements:
        z = np.zeros(0, object)
        return cls(np.zeros(0, np.int64), z, z, np.zeros(0), np.zeros(0), np.zeros(0, np.int64))


def movements(
    points: TrackPoints,
    track_cls: TrackClasses,
    polygons: list[Polygon] | tuple[Polygon, ...],
    anchor: str = "bottom_center",
    entry_lookback_s: float = 0.0,
    min_outside_px: float = 0.0,
) -> Movements:
    """Each track's movement from its first origin zone to its last destination zone (rule in the module docstring).

    track_cls: each track's class, the class a polygon's ``classes`` filter applies to. entry_lookback_s: how far
    back a track's start is carried to find the origin it came from unseen (0: not at all). min_outside_px: how far
    outside a zone a point must be for the track to have left it, for a U-turn (``min_crossing_distance_px``).
    """
    xy = anchor_points(points.xyxy, anchor)
    cls = point_track_classes(points, track_cls)
    inside = {
        p.id: class_mask(cls, p.class_ids) & p.contains(xy)
        for p in polygons
        if "origin" in p.roles or "destination" in p.roles
    }
    origins = [p.id for p in polygons if "origin" in p.roles]
    destinations = [p.id for p in polygons if "destination" in p.roles]
    o_track, o_point, o_zone = _extreme_point(points.track_id, [inside[z] for z in origins], first=True)
    if entry_lookback_s > 0 and origins:
        in_origin = np.logical_or.reduce([inside[z] for z in origins])
        behind = _origins_behind(
            points, xy, cls, [p for p in polygons if "origin" in p.roles], in_origin, entry_lookback_s
        )
        kept = ~np.isin(o_track, behind[0])  # an origin entered later comes after the one it came from
        order = np.argsort(np.r_[o_track[kept], behind[0]], kind="stable")
        o_track, o_point, o_zone = (np.r_[a[kept], b][order] for a, b in zip((o_track, o_point, o_zone), behind))
    d_track, d_point, d_zone = _extreme_point(points.track_id, [inside[z] for z in destinations], first=False)
    track, oi, di = np.intersect1d(o_track, d_track, assume_unique=True, return_indices=True)
    o_point, o_zone, d_point, d_zone = o_point[oi], o_zone[oi], d_point[di], d_zone[di]
    from_zone = np.asarray(origins, object)[o_zone] if len(track) else np.zeros(0, object)
    to_zone = np.asarray(destinations, object)[d_zone] if len(track) else np.zeros(0, object)

    ok = d_point > o_point
    same = ok & (from_zone == to_zone)
    by_id = {p.id: p for p in polygons}
    for zone_id in set(from_zone[same]):
        rows = np.flatnonzero(same & (from_zone == zone_id))
        away = ~inside[zone_id]
        out = np.flatnonzero(away)  # outside by a pixel of jitter is not out: the line rule's hold
        away[out] = shapely.distance(by_id[zone_id].geometry, shapely.points(xy[out])) > min_outside_px
        outside_so_far = np.cumsum(away)
        left = outside_so_far[d_point[rows]] > outside_so_far[o_point[rows]]  # a point clearly outside in between
        ok[rows] = left
    return Movements(
        track[ok],
        from_zone[ok],
        to_zone[ok],
        points.t_seconds[o_point[ok]],
        points.t_seconds[d_point[ok]],
        cls[o_point[ok]],
    )


def _origins_behind(
    points: TrackPoints,
    xy: np.ndarray,
    cls: np.ndarray,
    origins: list[Polygon],
    in_origin: np.ndarray,
    lookback_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The origin zone each track that starts outside every origin came from unseen (module docstring): track ids
    (T,), the index of each one's first point (T,) and of its zone in ``origins`` (T,), for the tracks that have one.

    xy: (M, 2) anchors of ``points``; cls: (M,) each point's track class, for the zones' class filters; in_origin:
    (M,) whether each point is inside an origin zone (of its class).
    """
    start, step = entry_steps(points, xy, lookback_s)
    outside = ~in_origin[start]
    start, step = start[outside], step[outside]
    zone = np.full(len(start), -1, np.int64)
    for k in range(LOOKBACK_SAMPLES, 0, -1):  # the earliest point of the step first
        at = xy[start] + step * (k / LOOKBACK_SAMPLES)
        for z, polygon in enumerate(origins):  # the first in the camera file where zones overlap
            hit = (zone < 0) & class_mask(cls[start], polygon.class_ids) & polygon.contains(at)
            zone[hit] = z
    found = zone >= 0
    return points.track_id[start[found]], start[found], zone[found]


def _extreme_point(
    track_id: np.ndarray, masks: list[np.ndarray], first: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per track, the first (or last) point inside any of the zones, and which zone (lowest index on ties).

    track_id: (M,) sorted. masks: Z arrays (M,) bool. Returns track ids (T,) sorted, point indices (T,) and zone
    indices (T,) into ``masks``.
    """
    tracks, point_idx, zone_idx = [], [], []
    for z, mask in enumerate(masks):
        idx = np.flatnonzero(mask)
        if not first:
            idx = idx[::-1]
        ids, pos = np.unique(track_id[idx], return_index=True)  # first occurrence in idx order
        tracks.append(ids)
        point_idx.append(idx[pos])
        zone_idx.append(np.full(len(ids), z, np.int64))
    if not tracks:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    track, point, zone = (np.concatenate(a) for a in (tracks, point_idx, zone_idx))
    order = np.lexsort((zone, point if first else -point, track))
    track, point, zone = track[order], point[order], zone[order]
    keep = np.r_[True, track[1:] != track[:-1]] if len(track) else np.zeros(0, bool)
    return track[keep], point[keep], zone[keep]


def od_matrix(
    moves: Movements, zone_ids: list[str] | tuple[str, ...] | None = None
) -> tuple[tuple[str, ...], np.ndarray]:
    """Origin-destination matrix: counts[i, j] = movements from ``zone_ids[i]`` to ``zone_ids[j]``.

    zone_ids: rows and columns, in this order (default: every zone in the movements, sorted); a movement between
    zones not listed is an error. Returns (zone_ids, counts (Z, Z) int64).
    """
    if zone_ids is None:
        zone_ids = sorted(set(moves.from_zone.tolist()) | set(moves.to_zone.tolist()))
    zone_ids = tuple(zone_ids)
    index = {z: i for i, z in enumerate(zone_ids)}
    missing = (set(moves.from_zone.tolist()) | set(moves.to_zone.tolist())) - set(index)
    if missing:
        raise ValueError(f"movements use zones not in zone_ids: {', '.join(sorted(missing))}")
    counts = np.zeros((len(zone_ids), len(zone_ids)), np.int64)
    rows = np.fromiter((index[z] for z in moves.from_zone), np.int64, len(moves))
    cols = np.fromiter((index[z] for z in moves.to_zone), np.int64, len(moves))
    np.add.at(counts, (rows, cols), 1)
    return zone_ids, counts
