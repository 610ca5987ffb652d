"""Line crossings: which track crossed which count line, in which direction, when (SPEC 6).

A crossing is a segment intersection between two consecutive anchor points of a track and a segment of the
polyline, so a fast vehicle that jumps over the line between two samples is still counted. Every step of every
track is tested against every segment of a line at once (a (steps, segments) array).

Jitter guard (hysteresis). The intersections of a track with a line cut the track into *runs*: the points before
the first intersection, between two intersections, after the last. Each run lies on one side of the line, the side
the intersection that opened it leads to (the first run: the side the first intersection leaves). A run *holds*
its side when one of its points is at least ``min_distance_px`` from the polyline (a run between two
intersections of the same step has no point and never holds). The track's side is that of the last run that held
(none before the first); a crossing is counted each time it changes, stamped with the intersection that opened the
run which made it change. So a track must have been clearly on one side and then clearly on the other: wiggles on
the line count nothing, a crossing followed by wiggles counts once at the last intersection, a U-turn counts once
each way. A track counts at most once per line and direction (its first such crossing).

Entering at the line (``entry_lookback_s`` > 0). A vehicle first seen on or just past a line crossed it unseen:
at 5 fps a car near the camera moves more than its own length between two frames, and vehicles come out from
under a bridge or a sign right at the line. Each track that starts at least ``entry_lookback_s`` into the video
gets a virtual first point, its first anchor carried back along its initial velocity (fitted over its first
second) by ``entry_lookback_s``; if that step crosses the line and the track then moves clearly away (the rule
above), it counts once. So that one vehicle never counts twice on one line, such an entry crossing is dropped when
another track crossed the same line in the same direction within ``entry_lookback_s`` + 1 s and two box heights
of where it appeared, and had ended by then (the vehicle was tracked up to the line by a track that then lost
it; a track still going when this one appears is another vehicle).

Sides use the image's own axes (y down): walking from a segment's first point to its last, a point is on the left
when ``cross(b - a, p - a) < 0``. Points exactly on a segment count as its right side, and a step through a vertex
is counted on one of the two segments only (half-open tests), so no crossing is counted twice or missed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.analytics.points import (
    TrackClasses,
    anchor_points,
    class_mask,
    point_track_classes,
    track_first_index,
    track_last_index,
)
from app.analytics.zones import CountLine
from app.common.trajectories import end_velocities
from app.values import TrackPoints


@dataclass(frozen=True)
class LineCrossings:
    """Counted crossings, sorted by time. C crossings, parallel arrays.

    track_id: (C,) int64. line_id: (C,) object (str). direction: (C,) object, the line's direction name.
    frame: (C,) int64 source frame nearest the crossing point. t_seconds: (C,) float64 time of the crossing point,
    interpolated between the two track points around it. cls: (C,) int64 the track's class.
    """

    track_id: np.ndarray
    line_id: np.ndarray
    direction: np.ndarray
    frame: np.ndarray
    t_seconds: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def empty(cls) -> LineCrossings:
        i, s = np.zeros(0, np.int64), np.zeros(0, object)
        return cls(i, s, s, i, np.zeros(0, np.float64), i)


def line_crossings(
    points: TrackPoints,
    track_cls: TrackClasses,
    lines: list[CountLine] | tuple[CountLine, ...],
    anchor: str = "bottom_center",
    min_distance_px: float = 3.0,
    entry_lookback_s: float = 0.0,
) -> LineCrossings:
    """Crossings of every track over every line (see the module docstring for the rules).

    points: the video's track points (only confirmed tracks should be passed). track_cls: each track's class, the
    class a line's ``classes`` filter is applied to. anchor: which point of the box crosses. min_distance_px: how far
    past the line (pixels, from the polyline) a track must get for a side to count. entry_lookback_s: how far back
    (seconds) a track's start is carried to count a vehicle first seen just past a line; 0 turns it off.
    """
    virtual = np.zeros(len(points), bool)
    if entry_lookback_s > 0 and len(points):
        points, virtual = _with_entry_points(points, anchor, entry_lookback_s)
    xy = anchor_points(points.xyxy, anchor)
    cls = point_track_classes(points, track_cls)
    steps = np.flatnonzero(points.track_id[1:] == points.track_id[:-1])  # step k: point k -> point k + 1
    first, last = track_first_index(points.track_id), track_last_index(points.track_id)
    parts, entry_parts = [], []
    for line in lines:
        keep = class_mask(cls[steps], line.class_ids)
        step, u, to_right = _line_crossings(points, xy, steps[keep], line.coords, min_distance_px)
        t0, t1 = points.t_seconds[step], points.t_seconds[step + 1]
        f0, f1 = points.frame[step], points.frame[step + 1]
        names = np.asarray(line.directions, object)
        parts.append(
            (
                points.track_id[step],
                np.full(len(u), line.id, object),
                names[np.where(to_right, 0, 1)],
                np.floor(f0 + u * (f1 - f0) + 0.5).astype(np.int64),
                t0 + u * (t1 - t0),
                cls[step],
            )
        )
        entry_parts.append((virtual[step], first[step], last[step]))
    if not parts:
        return LineCrossings.empty()
    columns = [np.concatenate(c) for c in zip(*parts)]
    if virtual.any():
        entry, first_point, last_point = (np.concatenate(c) for c in zip(*entry_parts))
        columns = _drop_repeated_entries(columns, entry, first_point, last_point, points, xy, entry_lookback_s)
    order = np.lexsort((columns[0], columns[4]))
    return LineCrossings(*(c[order] for c in columns))


def _with_entry_points(points: TrackPoints, anchor: str, lookback_s: float) -> tuple[TrackPoints, np.ndarray]:
    """``points`` with a virtual first point before each track that starts ``lookback_s`` or more into the video
    and has a second point within its first second: its first box moved back along its initial velocity by
    ``lookback_s`` (same frame, time ``t0 - lookback_s``). Returns the points and (M',) bool marking the virtual."""
    s, step = entry_steps(points, anchor_points(points.xyxy, anchor), lookback_s)
    shift = np.tile(step, 2).astype(np.float32)
    extra = TrackPoints(
        track_id=points.track_id[s],
        frame=points.frame[s],
        t_seconds=points.t_seconds[s] - lookback_s,
        xyxy=points.xyxy[s] + shift,
        conf=points.conf[s],
        cls=points.cls[s],
    )
    # concatenate sorts stably by (track_id, frame), so a virtual point stays before the real one of its frame
    is_virtual = np.r_[np.ones(len(extra), bool), np.zeros(len(points), bool)]
    order = np.lexsort((np.r_[extra.frame, points.frame], np.r_[extra.track_id, points.track_id]))
    return TrackPoints.concatenate([extra, points]), is_virtual[order]


def entry_steps(points: TrackPoints, xy: np.ndarray, lookback_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The entry rule's carried-back starts (module docstring; :mod:`app.analytics.movements` uses them for origin
    zones): the index of the first point of each track that starts ``lookback_s`` or more into the video and has a
    second point within its first second, (S,), and the step back from that point along the track's initial
    velocity over ``lookback_s``, (S, 2) pixels. xy: (M, 2) anchors of ``points``."""
    if len(points) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2))
    starts = np.flatnonzero(np.r_[True, points.track_id[1:] != points.track_id[:-1]])
    ends = track_last_index(points.track_id)[starts]
    velocity, measured = end_velocities(points.t_seconds, xy, starts, ends, 1.0, at_start=True)
    chosen = measured & (points.t_seconds[starts] >= lookback_s)
    return starts[chosen], -velocity[chosen] * lookback_s


def _drop_repeated_entries(
    columns: list[np.ndarray],
    entry: np.ndarray,
    first: np.ndarray,
    last: np.ndarray,
    points: TrackPoints,
    xy: np.ndarray,
    lookback_s: float,
) -> list[np.ndarray]:
    """Drop the entry crossings that continue another track's crossing (the module doc says when).

    columns: the LineCrossings columns, (C,) each. entry: (C,) bool, crossings opened by a virtual point.
    first/last: (C,) index of the first/last point of each crossing's track. xy: (M, 2) anchors of ``points``.
    """
    track, line, direction = columns[0], columns[1], columns[2]
    t = points.t_seconds
    height = points.xyxy[:, 3] - points.xyxy[:, 1]
    drop = np.zeros(len(track), bool)
    for e in np.flatnonzero(entry).tolist():
        start = first[e] + 1  # the track's first real point, after its virtual one
        other = (~entry) & (track != track[e]) & (line == line[e]) & (direction == direction[e])
        ended = t[last] <= t[start] + 1e-9  # the other track was gone when this one appeared
        recent = t[start] - t[last] <= lookback_s + 1.0
        near = np.linalg.norm(xy[last] - xy[start], axis=1) <= 2.0 * max(float(height[start]), 1.0)
        drop[e] = (other & ended & recent & near).any()
    return [c[~drop] for c in columns]


def _line_crossings(
    points: TrackPoints, xy: np.ndarray, steps: np.ndarray, vertices: np.ndarray, min_distance_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counted crossings of one line.

    xy: (M, 2) anchors. steps: (N,) indices k of the steps k -> k + 1 to test. vertices: (V, 2) the polyline.
    Returns the step of each crossing (C,) int64, its position along the step u (C,) float64 in [0, 1] and whether
    it goes from the left side to the right one (C,) bool.
    """
    step, u, to_right = segment_intersections(xy[steps], xy[steps + 1], vertices)
    step = steps[step]
    order = np.lexsort((u, step))  # time order: steps are in track-then-frame order, u orders within a step
    step, u, to_right = step[order], u[order], to_right[order]
    if len(step) == 0:
        return step, u, to_right

    track = points.track_id[step]
    first = np.r_[True, track[1:] != track[:-1]]  # the first intersection of each track
    # Runs: for each track the run before its first intersection, then one after each intersection.
    # Run of an intersection e: points step[e] + 1 .. (step of the next intersection, or the track's last point).
    last = track_last_index(points.track_id)[step]
    next_step = np.r_[step[1:], 0]
    after_end = np.where(np.r_[~first[1:], False], next_step, last) + 1  # exclusive
    before_start = track_first_index(points.track_id)[step[first]]
    run_start = np.concatenate([before_start, step + 1])
    run_end = np.concatenate([step[first] + 1, after_end])
    run_right = np.concatenate([~to_right[first], to_right])  # side of the run: True = right
    run_event = np.concatenate([np.flatnonzero(first), np.arange(len(step))])  # intersection bounding the run
    run_kind = np.r_[np.zeros(first.sum(), np.int8), np.ones(len(step), np.int8)]  # 0 before, 1 after
    order = np.lexsort((run_kind, run_event))
    run_start, run_end, run_right, run_event, run_kind = (
        a[order] for a in (run_start, run_end, run_right, run_event, run_kind)
    )

    distance = np.zeros(len(xy))
    near = np.isin(points.track_id, np.unique(track))
    distance[near] = distance_to_polyline(xy[near], vertices)
    holds = _range_max(distance, run_start, run_end) >= min_distance_px

    # The side changes between consecutive holding runs of the same track.
    h_track = track[run_event[holds]]
    h_right = run_right[holds]
    h_event = np.where(run_kind[holds] == 1, run_event[holds], -1)
    change = np.zeros(len(h_track), bool)
    change[1:] = (h_track[1:] == h_track[:-1]) & (h_right[1:] != h_right[:-1])
    event = h_event[change]  # always an "after" run: a track's first holding run never changes the side
    # At most once per track and direction: keep the first.
    key = track[event] * 2 + to_right[event]
    _, first_of_key = np.unique(key, return_index=True)
    event = np.sort(event[first_of_key])
    return step[event], u[event], to_right[event]


def segment_intersections(
    p: np.ndarray, q: np.ndarray, vertices: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersections of N steps ``p -> q`` with the V - 1 segments of a polyline.

    p, q: (N, 2) step ends. vertices: (V, 2). Returns, per intersection: the step index (I,) int64, the position
    along the step u (I,) float64 in [0, 1], and whether it goes from the segment's left side to its right (I,) bool.
    """
    a, b = vertices[:-1], vertices[1:]  # (S, 2)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    box = (hi >= vertices.min(0)).all(1) & (lo <= vertices.max(0)).all(1)  # cheap reject far from the line
    idx = np.flatnonzero(box)
    p, q = p[idx, None, :], q[idx, None, :]  # (n, 1, 2) against (S, 2)
    ab = b - a
    side_p = _cross(ab, p - a)  # (n, S): < 0 left of the segment, >= 0 right (half-open)
    side_q = _cross(ab, q - a)
    pq = q - p
    a_off = _cross(pq, a - p)  # which side of the step each segment end lies (half-open too)
    b_off = _cross(pq, b - p)
    hit = ((side_p < 0) != (side_q < 0)) & ((a_off < 0) != (b_off < 0))
    n_i, s_i = np.nonzero(hit)
    dp, dq = side_p[n_i, s_i], side_q[n_i, s_i]
    u = np.clip(dp / (dp - dq), 0.0, 1.0)
    return idx[n_i].astype(np.int64), u, dp < 0


def distance_to_polyline(xy: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Euclidean distance of points to a polyline. xy: (K, 2), vertices: (V, 2) -> (K,) float64 pixels."""
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    rel = xy[:, None, :] - a  # (K, S, 2)
    t = np.clip((rel * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    gap = rel - t[..., None] * ab
    return np.sqrt((gap * gap).sum(-1)).min(axis=1)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _range_max(values: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """max(values[start[i]:end[i]]) for each i, -inf for an empty range. start <= end <= len(values)."""
    if len(start) == 0:
        return np.zeros(0)
    padded = np.r_[values, -np.inf]
    bounds = np.empty(2 * len(start), np.int64)
    bounds[0::2], bounds[1::2] = start, end
    out = np.maximum.reduceat(padded, bounds)[0::2]
    return np.where(end > start, out, -np.inf)
