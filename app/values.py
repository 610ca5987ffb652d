"""Values that cross stage boundaries: small frozen dataclasses of numpy arrays.

Coordinates are pixels of the source frame, boxes are ``(x1, y1, x2, y2)`` with ``x2 > x1`` and ``y2 > y1``;
times are seconds; class ids index :data:`app.CLASS_NAMES` (``-1`` when unknown).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Frame:
    """One decoded (and possibly sampled) video frame.

    index: 0-based index of the frame in the source video (not in the sampled stream).
    t_seconds: time of the frame since the start of the video.
    image: (H, W, 3) uint8 array, BGR channel order as OpenCV decodes it.
    """

    index: int
    t_seconds: float
    image: np.ndarray


@dataclass(frozen=True)
class Detections:
    """Detections of one frame.

    xyxy: (N, 4) float32 boxes in source pixels.
    conf: (N,) float32 detector confidence in [0, 1].
    cls: (N,) int64 class ids (``-1`` unknown).
    """

    xyxy: np.ndarray
    conf: np.ndarray
    cls: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.xyxy)
        if self.xyxy.shape != (n, 4) or self.conf.shape != (n,) or self.cls.shape != (n,):
            raise ValueError(
                f"Detections arrays disagree: xyxy {self.xyxy.shape}, conf {self.conf.shape}, cls {self.cls.shape}"
            )

    @classmethod
    def empty(cls) -> Detections:
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64))

    @classmethod
    def from_arrays(cls, xyxy: ArrayLike, conf: ArrayLike, cls_ids: ArrayLike) -> Detections:
        """Build from array-likes, converting to the canonical dtypes."""
        return cls(
            np.asarray(xyxy, np.float32).reshape(-1, 4),
            np.asarray(conf, np.float32).reshape(-1),
            np.asarray(cls_ids, np.int64).reshape(-1),
        )

    def __len__(self) -> int:
        return len(self.xyxy)

    def select(self, mask_or_index: np.ndarray) -> Detections:
        """The subset picked by a boolean mask or an index array."""
        return Detections(self.xyxy[mask_or_index], self.conf[mask_or_index], self.cls[mask_or_index])


_NOT_GIVEN = np.zeros(0, bool)
"""The default of :attr:`TrackPoints.interpolated`, replaced by one False per row (an identity marker, never kept)."""


@dataclass(frozen=True)
class TrackPoints:
    """Points of many tracks of one video, one row per (track, frame), sorted by track_id then frame.

    track_id: (M,) int64 track ids, unique within a video.
    frame: (M,) int64 0-based source frame index.
    t_seconds: (M,) float64 seconds since the start of the video.
    xyxy: (M, 4) float32 boxes in source pixels.
    conf: (M,) float32 detection confidence of the matched detection.
    cls: (M,) int64 class id of the matched detection.
    interpolated: (M,) bool True for a point the batch refinement filled into a gap (no detection matched
    there; conf and cls are those of the detection before the gap). Left out at construction: all False.
    """

    track_id: np.ndarray
    frame: np.ndarray
    t_seconds: np.ndarray
    xyxy: np.ndarray
    conf: np.ndarray
    cls: np.ndarray
    interpolated: np.ndarray = field(default_factory=lambda: _NOT_GIVEN)

    def __post_init__(self) -> None:
        m = len(self.track_id)
        if self.interpolated is _NOT_GIVEN:
            object.__setattr__(self, "interpolated", np.zeros(m, bool))
        shapes = [a.shape for a in (self.frame, self.t_seconds, self.conf, self.cls, self.interpolated)]
        if any(s != (m,) for s in shapes) or self.xyxy.shape != (m, 4):
            raise ValueError(f"TrackPoints arrays disagree: {m} track ids, shapes {shapes}, xyxy {self.xyxy.shape}")

    @classmethod
    def empty(cls) -> TrackPoints:
        return cls(
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, np.float64),
            np.zeros((0, 4), np.float32),
            np.zeros(0, np.float32),
            np.zeros(0, np.int64),
        )

    @classmethod
    def concatenate(cls, parts: list[TrackPoints]) -> TrackPoints:
        """Join parts and sort by (track_id, frame)."""
        if not parts:
            return cls.empty()
        tid = np.concatenate([p.track_id for p in parts])
        frame = np.concatenate([p.frame for p in parts])
        order = np.lexsort((frame, tid))
        return cls(
            tid[order],
            frame[order],
            np.concatenate([p.t_seconds for p in parts])[order],
            np.concatenate([p.xyxy for p in parts])[order],
            np.concatenate([p.conf for p in parts])[order],
            np.concatenate([p.cls for p in parts])[order],
            np.concatenate([p.interpolated for p in parts])[order],
        )

    def __len__(self) -> int:
        return len(self.track_id)

    def select(self, mask_or_index: np.ndarray) -> TrackPoints:
        """The rows picked by a boolean mask or an index array (in the index's order), every column kept."""
        return TrackPoints(
            self.track_id[mask_or_index],
            self.frame[mask_or_index],
            self.t_seconds[mask_or_index],
            self.xyxy[mask_or_index],
            self.conf[mask_or_index],
            self.cls[mask_or_index],
            self.interpolated[mask_or_index],
        )


@dataclass(frozen=True)
class TrackSummary:
    """One row per track of a video (the ``tracks`` table).

    track_id: (K,) int64; cls: (K,) int64 confidence-weighted vote over the track's detections;
    first_frame/last_frame: (K,) int64; first_t/last_t: (K,) float64 seconds; n_points: (K,) int64;
    mean_conf: (K,) float32.
    """

    track_id: np.ndarray
    cls: np.ndarray
    first_frame: np.ndarray
    last_frame: np.ndarray
    first_t: np.ndarray
    last_t: np.ndarray
    n_points: np.ndarray
    mean_conf: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def from_rows(cls, rows: list[tuple[int, int, int, int, float, float, int, float]]) -> TrackSummary:
        """K rows, sorted by track_id, from ``(track_id, cls, first_frame, last_frame, first_t, last_t, n_points,
        mean_conf)`` tuples (a finished track's, or a stored ``tracks`` row's)."""
        rows = sorted(rows)
        columns = list(zip(*rows)) if rows else [()] * 8
        return cls(
            track_id=np.asarray(columns[0], np.int64),
            cls=np.asarray(columns[1], np.int64),
            first_frame=np.asarray(columns[2], np.int64),
            last_frame=np.asarray(columns[3], np.int64),
            first_t=np.asarray(columns[4], np.float64),
            last_t=np.asarray(columns[5], np.float64),
            n_points=np.asarray(columns[6], np.int64),
            mean_conf=np.asarray(columns[7], np.float32),
        )

    @classmethod
    def from_points(cls, points: TrackPoints) -> TrackSummary:
        """One row per track of ``points``; the class is the confidence-weighted vote over its points, and the
        mean confidence that of its detected (not interpolated) points."""
        tid, start, n = np.unique(points.track_id, return_index=True, return_counts=True)
        end = start + n - 1
        known = points.cls >= 0
        row = np.searchsorted(tid, points.track_id)
        votes = np.zeros((len(tid), max(int(points.cls.max(initial=-1)) + 1, 1)), np.float64)
        np.add.at(votes, (row[known], points.cls[known]), points.conf[known].astype(np.float64))
        cls_vote = np.where(votes.sum(axis=1) > 0, votes.argmax(axis=1), -1)
        real = ~points.interpolated  # interpolated points have no detection: they count as points only
        n_real = np.bincount(row[real], minlength=len(tid))
        mean_conf = np.bincount(row[real], weights=points.conf[real], minlength=len(tid)) / np.maximum(n_real, 1)
        return cls(
            track_id=tid.astype(np.int64),
            cls=cls_vote.astype(np.int64),
            first_frame=points.frame[start],
            last_frame=points.frame[end],
            first_t=points.t_seconds[start],
            last_t=points.t_seconds[end],
            n_points=n.astype(np.int64),
            mean_conf=mean_conf.astype(np.float32),
        )
