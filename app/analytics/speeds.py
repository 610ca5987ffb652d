"""Speeds from a calibrated camera: ground positions of track points, a smoothed speed series, the speed at each
line crossing and each track's mean speed (pure, numpy).

A point's ground position is its anchor (the point that crosses lines, bottom centre by default) mapped through
the camera's homography (:mod:`app.analytics.calibration`). Box jitter of a few pixels is a few decimetres on
the ground, so speeds are not differences of consecutive points: each point's velocity is the slope of a
least-squares straight line fitted to the track's ground positions within ``window_s`` seconds around it (a local
linear regression, the first-order Savitzky-Golay filter on irregular sampling; Savitzky and Golay, Anal. Chem.
36 (1964) 1627). For motion of constant acceleration the centred fit is exact, and it needs no regular sampling,
so dropped frames and sampled streams are fine.

Points whose box touches the frame border are left out: a vehicle entering or leaving the picture has a clipped
box, whose anchor moves at a fraction of the vehicle's speed. Their speed is NaN, as is that of points of a track
with fewer than ``min_points`` usable points in the window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.analytics.calibration import Calibration
from app.analytics.crossings import LineCrossings
from app.analytics.points import TrackClasses, anchor_points, point_track_classes
from app.values import TrackPoints

MS_TO_KMH = 3.6
DEFAULT_WINDOW_S = 1.0
EDGE_MARGIN_PX = 2.0
MIN_POINTS = 3
NEAREST_S = 0.5
TIME_EPS_S = 1e-6


@dataclass(frozen=True)
class SpeedSeries:
    """Ground positions and smoothed speeds of every track point (aligned with :class:`TrackPoints` rows).

    ground: (M, 2) float64 metres in the calibration's plane (NaN above the horizon). speed_kmh: (M,) float64
    smoothed speed, NaN where unknown (box at the frame border, too few points in the window).
    """

    ground: np.ndarray
    speed_kmh: np.ndarray


@dataclass(frozen=True)
class TrackSpeeds:
    """One row per track with a known speed. track_id: (K,) int64. mean_speed_kmh: (K,) float64, the time-weighted
    mean of the smoothed speed over the track's usable points. distance_m: (K,) float64 ground distance covered
    between its first and last usable point (from the smoothed speed). duration_s: (K,) float64 that time span.
    cls: (K,) int64 the track's class (-1 when not given)."""

    track_id: np.ndarray
    mean_speed_kmh: np.ndarray
    distance_m: np.ndarray
    duration_s: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def empty(cls) -> TrackSpeeds:
        f = np.zeros(0, np.float64)
        return cls(np.zeros(0, np.int64), f, f, f, np.zeros(0, np.int64))


def ground_positions(points: TrackPoints, calibration: Calibration, anchor: str = "bottom_center") -> np.ndarray:
    """Anchor of every point on the ground: (M, 2) float64 metres (NaN above the horizon).

    ``calibration`` must be in the pixels of the points' frame (``CameraZones.rescaled`` does that).
    """
    return calibration.to_ground(anchor_points(points.xyxy, anchor))


def inside_frame(xyxy: np.ndarray, frame_size: tuple[int, int], margin_px: float = EDGE_MARGIN_PX) -> np.ndarray:
    """Which boxes (M, 4) keep ``margin_px`` from every border of a ``(width, height)`` frame: (M,) bool."""
    width, height = frame_size
    b = np.asarray(xyxy, np.float64).reshape(-1, 4)
    inside_x = (b[:, 0] > margin_px) & (b[:, 2] < width - margin_px)
    return inside_x & (b[:, 1] > margin_px) & (b[:, 3] < height - margin_px)


def smoothed_speed(
    track_id: np.ndarray,
    t_seconds: np.ndarray,
    ground: np.ndarray,
    usable: np.ndarray,
    window_s: float = DEFAULT_WINDOW_S,
    min_points: int = MIN_POINTS,
) -> np.ndarray:
    """Speed (M,) m/s at every point from a local linear fit of the ground positions over ``window_s`` seconds.

    track_id, t_seconds: (M,) sorted by track then time. ground: (M, 2) metres. usable: (M,) bool, the points
    that may enter a fit (and get a speed). The window of a point is ``[t - window_s / 2, t + window_s / 2]``
    within its track; its slope comes from the sums over each window, so the whole series costs O(M log M + M W),
    W the points in a window.
    """
    m = len(track_id)
    speed = np.full(m, np.nan)
    usable = usable & np.isfinite(ground).all(axis=1)
    idx = np.flatnonzero(usable)
    if len(idx) == 0:
        return speed
    tid, t, xy = track_id[idx], t_seconds[idx], ground[idx]
    # Times relative to each track's first usable point, so the sums keep their precision on long videos.
    first = np.r_[True, tid[1:] != tid[:-1]]
    t = t - t[np.maximum.accumulate(np.where(first, np.arange(len(t)), 0))]
    # Windows as ranges of the usable points: search on a key that orders tracks apart and times within them.
    rank = np.cumsum(first) - 1
    span = float(t.max()) + window_s + 1.0
    key = rank * span + t
    half = window_s / 2 + TIME_EPS_S  # so that float noise in the times never makes a window lopsided
    lo = np.searchsorted(key, key - half, side="left")
    hi = np.searchsorted(key, key + half, side="right")

    def window_sum(values: np.ndarray) -> np.ndarray:
        # each window summed on its own (not as a difference of prefix sums over the video), so a track's speed
        # does not depend on the tracks before it: a video stored in windows gets the same speeds as in one piece
        padded = np.concatenate([values, np.zeros((1,) + values.shape[1:])])
        return np.add.reduceat(padded, np.stack([lo, hi], axis=1).ravel(), axis=0)[::2]

    n = (hi - lo).astype(np.float64)
    st, stt = window_sum(t), window_sum(t * t)
    sx, stx = window_sum(xy), window_sum(xy * t[:, None])
    denominator = n * stt - st * st
    ok = (n >= min_points) & (denominator > 1e-12 * np.maximum(n * stt, 1e-300))
    velocity = (n[:, None] * stx - st[:, None] * sx) / np.where(ok, denominator, 1.0)[:, None]
    speed[idx[ok]] = np.hypot(velocity[ok, 0], velocity[ok, 1])
    return speed


def speed_series(
    points: TrackPoints,
    calibration: Calibration,
    frame_size: tuple[int, int],
    anchor: str = "bottom_center",
    window_s: float = DEFAULT_WINDOW_S,
) -> SpeedSeries:
    """Ground positions and smoothed speeds (km/h) of every point of ``points`` (one video).

    calibration and frame_size: in the pixels of the points (the video's width, height).
    """
    ground = ground_positions(points, calibration, anchor)
    usable = inside_frame(points.xyxy, frame_size)
    speed = smoothed_speed(points.track_id, points.t_seconds, ground, usable, window_s)
    return SpeedSeries(ground, speed * MS_TO_KMH)


def crossing_speeds(crossings: LineCrossings, points: TrackPoints, series: SpeedSeries) -> np.ndarray:
    """Speed (C,) km/h of each crossing: the track's smoothed speed interpolated at the crossing time.

    With a known speed on one side of the crossing only (the other side at the frame border), that one is used
    when it is at most :data:`NEAREST_S` away; otherwise NaN.
    """
    out = np.full(len(crossings), np.nan)
    known = np.isfinite(series.speed_kmh)
    if not known.any() or len(crossings) == 0:
        return out
    tid, t, v = points.track_id[known], points.t_seconds[known], series.speed_kmh[known]
    first = np.r_[True, tid[1:] != tid[:-1]]
    rank = np.cumsum(first) - 1
    track_ids = tid[first]
    span = 2.0 * float(np.abs(points.t_seconds).max(initial=0.0)) + 2.0  # keeps tracks apart in the search key
    pos = np.minimum(np.searchsorted(track_ids, crossings.track_id), len(track_ids) - 1)
    has = track_ids[pos] == crossings.track_id
    tc = crossings.t_seconds
    after = np.searchsorted(rank * span + t, pos * span + tc, side="left")
    before = after - 1
    ok_before = has & (before >= 0) & (rank[np.maximum(before, 0)] == pos)
    ok_after = has & (after < len(t)) & (rank[np.minimum(after, len(t) - 1)] == pos)
    b, a = np.maximum(before, 0), np.minimum(after, len(t) - 1)
    both = ok_before & ok_after
    gap = t[a] - t[b]
    w = np.where(gap > 0, (tc - t[b]) / np.where(gap > 0, gap, 1.0), 0.0)
    out[both] = (v[b] + w * (v[a] - v[b]))[both]
    only_b = ok_before & ~ok_after & (np.abs(tc - t[b]) <= NEAREST_S)
    only_a = ok_after & ~ok_before & (np.abs(t[a] - tc) <= NEAREST_S)
    out[only_b], out[only_a] = v[b][only_b], v[a][only_a]
    return out


def track_speeds(points: TrackPoints, series: SpeedSeries, track_cls: TrackClasses | None = None) -> TrackSpeeds:
    """Time-weighted mean speed of each track over its usable points (trapezoids between consecutive ones).

    track_cls: each track's class for :attr:`TrackSpeeds.cls` (None: -1, unknown).
    """
    known = np.isfinite(series.speed_kmh)
    point_cls = point_track_classes(points, track_cls if track_cls is not None else {})[known]
    tid, t, v = points.track_id[known], points.t_seconds[known], series.speed_kmh[known]
    if len(tid) == 0:
        return TrackSpeeds.empty()
    same = tid[1:] == tid[:-1]
    dt = np.where(same, np.diff(t), 0.0)
    area = dt * (v[1:] + v[:-1]) / 2  # km/h x s
    ids, start = np.unique(tid, return_index=True)
    row = np.searchsorted(ids, tid[:-1])
    duration = np.bincount(row, weights=dt, minlength=len(ids))
    integral = np.bincount(row, weights=area, minlength=len(ids))
    single = duration <= 0
    mean = np.where(single, v[start], integral / np.where(single, 1.0, duration))
    return TrackSpeeds(ids.astype(np.int64), mean, integral / MS_TO_KMH, duration, point_cls[start])
