"""One track's state (tentative -> confirmed -> deleted), its observations and its class vote, and the live
tracks of a video.

The Kalman states of all live tracks are stacked in :class:`LiveTracks`, so prediction is one batched
operation; a :class:`Track` holds what is per-track bookkeeping: counters, the matched detections (the track's
points) and the appearance gallery. When a state changes is the lifecycle's decision
(:mod:`app.track.lifecycle`).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from enum import IntEnum

import numpy as np

from app.track.nn_matching import add_to_gallery
from app.values import TrackPoints


class TrackState(IntEnum):
    TENTATIVE = 1
    """Born from an unmatched detection; deleted at its first miss (or, with a lifecycle in seconds, once unseen
    for ``tentative_max_gap_s``); confirmed after ``n_init`` hits (or ``confirm_s`` worth of them)."""
    CONFIRMED = 2
    """Enters the matching cascade; survives up to ``max_age`` consecutive missed frames."""
    DELETED = 3


class Track:
    """Bookkeeping of one track.

    serial: birth order within the video (internal). track_id: 0 until confirmed, then the public id (1, 2, ...
    in order of confirmation). hits: matched frames. time_since_update: frames since the last match (0 right
    after one). gallery: (G, D) float32 appearance features of the last G <= ``nn_budget`` matches, or None.
    feature_frame: frame of the newest gallery feature (a large negative number before the first). crowded: one
    of its hits had another detection close by (``LifecycleConfig.crowded_n_init``; read while it is tentative).
    """

    def __init__(self, serial: int) -> None:
        self.serial = serial
        self.track_id = 0
        self.state = TrackState.TENTATIVE
        self.hits = 0
        self.time_since_update = 0
        self.gallery: np.ndarray | None = None
        self.feature_frame = -(2**62)
        self.crowded = False
        self._frames: list[int] = []
        self._t_seconds: list[float] = []
        self._boxes: list[Sequence[float]] = []
        self._conf: list[float] = []
        self._conf_sum = 0.0
        self._centres: list[tuple[float, float]] = []
        self._cls: list[int] = []
        self._class_weight: dict[int, float] = {}

    @property
    def is_confirmed(self) -> bool:
        return self.state == TrackState.CONFIRMED

    def record_hit(
        self,
        frame_index: int,
        t_seconds: float,
        box: Sequence[float],
        conf: float,
        cls: int,
        n_init: int,
        feature: np.ndarray | None = None,
        nn_budget: int = 100,
    ) -> bool:
        """Store a matched detection (box: x1, y1, x2, y2 pixels); True when this hit confirms the track.

        n_init: the hits that confirm a tentative track now (the tracker's lifecycle rule decides it)."""
        self.hits += 1
        self.time_since_update = 0
        self._frames.append(frame_index)
        self._t_seconds.append(t_seconds)
        self._boxes.append(box)
        self._conf.append(conf)
        self._conf_sum += conf
        self._centres.append(((box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0))
        self._cls.append(cls)
        self._class_weight[cls] = self._class_weight.get(cls, 0.0) + conf
        if feature is not None:
            self.gallery = add_to_gallery(self.gallery, feature, nn_budget)
            self.feature_frame = frame_index
        if self.state == TrackState.TENTATIVE and self.hits >= n_init:
            self.state = TrackState.CONFIRMED
            return True
        return False

    def mark_missed(self, max_age: int) -> None:
        """No detection this frame: a tentative track dies, a confirmed one after more than ``max_age`` misses."""
        if self.state == TrackState.TENTATIVE or self.time_since_update > max_age:
            self.state = TrackState.DELETED

    def expire(self, t_seconds: float, tentative_max_gap_s: float, max_age_s: float) -> None:
        """No detection this frame (lifecycle in seconds): a tentative track dies once unseen for more than
        ``tentative_max_gap_s``, a confirmed one for more than ``max_age_s``."""
        limit = tentative_max_gap_s if self.state == TrackState.TENTATIVE else max_age_s
        if t_seconds - self._t_seconds[-1] > limit + 1e-9:
            self.state = TrackState.DELETED

    @property
    def first_seen_s(self) -> float:
        """Time of the track's first hit, seconds."""
        return self._t_seconds[0]

    @property
    def last_seen_s(self) -> float:
        """Time of the track's newest hit, seconds."""
        return self._t_seconds[-1]

    def mean_conf(self) -> float:
        return self._conf_sum / len(self._conf)

    def speed(self, window_s: float) -> float:
        """Speed of the box's centre over its hits in the last ``window_s`` seconds, in box heights per second
        (inf with a single hit there: unknown)."""
        t = self._t_seconds
        first = bisect.bisect_left(t, t[-1] - window_s)  # a long parked track has many hits: no array of them
        if first >= len(t) - 1:
            return float("inf")
        (ax, ay), (bx, by) = self._centres[first], self._centres[-1]
        shift = np.hypot(bx - ax, by - ay)
        height = max(float(self._boxes[-1][3] - self._boxes[-1][1]), 1.0)
        return float(shift / height / (t[-1] - t[first]))

    def heading(self, hits: int = 3) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)``: the box centre ``hits`` hits before the newest (or at the first hit), then at the
        newest; the track's recent heading runs from the first to the second."""
        return (*self._centres[max(0, len(self._centres) - 1 - hits)], *self._centres[-1])

    def voted_class(self) -> int:
        """The class with the largest summed detection confidence (ties: the smaller id); -1 before any hit."""
        if not self._class_weight:
            return -1
        return max(self._class_weight.items(), key=lambda item: (item[1], -item[0]))[0]

    def points(self) -> TrackPoints:
        """The matched detections of this track, tentative phase included, as (M,) rows in frame order."""
        m = len(self._frames)
        return TrackPoints(
            track_id=np.full(m, self.track_id, np.int64),
            frame=np.asarray(self._frames, np.int64),
            t_seconds=np.asarray(self._t_seconds, np.float64),
            xyxy=np.asarray(self._boxes, np.float32).reshape(m, 4),
            conf=np.asarray(self._conf, np.float32),
            cls=np.asarray(self._cls, np.int64),
        )

    def summary_row(self) -> tuple[int, int, int, int, float, float, int, float]:
        """``(track_id, cls, first_frame, last_frame, first_t, last_t, n_points, mean_conf)`` of this track."""
        return (
            self.track_id,
            self.voted_class(),
            self._frames[0],
            self._frames[-1],
            self._t_seconds[0],
            self._t_seconds[-1],
            len(self._frames),
            float(np.mean(self._conf)),
        )


class LiveTracks:
    """The live tracks of one video (tentative and confirmed, in birth order) with their Kalman states stacked.

    tracks: the T tracks. mean: (T, 8) Kalman means, cov: (T, 8, 8) covariances, aligned with ``tracks``.
    obs_mean, obs_cov: each track's state right after its newest hit; obs_z: (T, 4) that hit's measurement.
    """

    def __init__(self) -> None:
        self.tracks: list[Track] = []
        self.mean = np.zeros((0, 8))
        self.cov = np.zeros((0, 8, 8))
        self.obs_mean = np.zeros((0, 8))
        self.obs_cov = np.zeros((0, 8, 8))
        self.obs_z = np.zeros((0, 4))

    def __len__(self) -> int:
        return len(self.tracks)

    def confirmed(self) -> np.ndarray:
        """(T,) bool: which tracks are confirmed."""
        return np.fromiter((t.is_confirmed for t in self.tracks), bool, len(self.tracks))

    def add(self, tracks: list[Track], mean: np.ndarray, cov: np.ndarray, z: np.ndarray) -> None:
        """Append newborn ``tracks`` with their initial states (B, 8), (B, 8, 8) and measurements (B, 4)."""
        self.tracks.extend(tracks)
        self.mean = np.concatenate([self.mean, mean])
        self.cov = np.concatenate([self.cov, cov])
        self.obs_mean = np.concatenate([self.obs_mean, mean])
        self.obs_cov = np.concatenate([self.obs_cov, cov])
        self.obs_z = np.concatenate([self.obs_z, z])

    def observe(self, rows: np.ndarray, mean: np.ndarray, cov: np.ndarray, z: np.ndarray) -> None:
        """The tracks at ``rows`` (M,) were updated with measurements ``z`` (M, 4) to ``mean``, ``cov``."""
        self.mean[rows], self.cov[rows] = mean, cov
        self.obs_mean[rows], self.obs_cov[rows] = mean, cov
        self.obs_z[rows] = z

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the tracks where ``mask`` (T,) is True."""
        self.tracks = [track for track, keep in zip(self.tracks, mask.tolist()) if keep]
        self.mean, self.cov = self.mean[mask], self.cov[mask]
        self.obs_mean, self.obs_cov, self.obs_z = self.obs_mean[mask], self.obs_cov[mask], self.obs_z[mask]
