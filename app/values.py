"""Values that cross stage boundaries: small frozen dataclasses of numpy arrays, and the one :class:`Video`.

Coordinates are pixels of the source frame, boxes are ``(x1, y1, x2, y2)`` with ``x2 > x1`` and ``y2 > y1``;
times are seconds; class ids index :data:`app.CLASS_NAMES` (``-1`` when unknown).

:class:`Video` and :class:`VideoStatus` live here, below every stage, because three layers fill or read the same
value: ``video`` (the reader's stream facts, the start time's origin), ``store`` (the ``videos`` row) and ``job``
(which carries it from planning to landing, see :mod:`app.job.lifecycle`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path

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


class RunStatus(StrEnum):
    """What ``runs.status`` stores for a run (the strings users' SQL reads)."""

    RUNNING = "running"
    """Started and not finished; a run whose recorded process is gone is closed as interrupted."""
    OK = "ok"
    """Finished with no video failed."""
    FAILED = "failed"
    """Finished with a video failed, or ended on an error."""
    INTERRUPTED = "interrupted"
    """Stopped early by a signal, or its process died."""


class VideoStatus(StrEnum):
    """What became of a video. The first three are what ``videos.status`` stores (the strings users' SQL reads);
    the last three are what a run did with a video whose stored state it left alone."""

    PROCESSING = "processing"
    """Claimed by a live process (``owner_pid``/``owner_host``); its earlier rows, if any, are still there."""
    DONE = "done"
    """Its rows are stored (a done video whose points ``db prune`` deleted has ``points_pruned_at`` set)."""
    FAILED = "failed"
    """It has an error and no rows."""
    REANALYSED = "re-analysed"
    """Done before; its events were recomputed from its stored tracks."""
    SKIPPED = "skipped"
    """Done before with the same model and config, or left as it was for a reason given with it."""
    BUSY = "busy"
    """Another live run is processing it."""


def video_id_for(sha256: str) -> int:
    """The video id of a file: its SHA-256's first 15 hex digits as an integer (< 2**60, fits BIGINT).

    >>> video_id_for("00000000000000f" + "0" * 49)
    15
    """
    if len(sha256) < 15:
        raise ValueError(f"not a SHA-256 hex digest: {sha256!r}")
    return int(sha256[:15], 16)


STREAM_FACTS = ("fps", "frame_count", "width", "height", "fourcc", "frames_decoded")
"""The fields of :class:`Video` that reading the file tells (the rest is known before it is opened)."""


@dataclass(frozen=True)
class Video:
    """One video file, from discovery to the ``videos`` row: its identity, origin, stream facts and the hashes
    its rows depend on. Each step of its life fills in more (``dataclasses.replace``); nothing else describes a
    video. A stream fact is added here, in :data:`STREAM_FACTS` and in :func:`app.video.reader.probe`: the shard
    manifest and the ``videos`` row (a column of the same name) carry it on their own.

    Origin (:func:`app.video.start_time.video_origin`): ``camera_id``; ``recorded_at``, the naive UTC start of
    the recording (frame 0; an aware time is converted); ``start_source``, where it came from (filename, sidecar,
    mtime; unknown for a video that failed before, import for imported tracks).
    Identity: ``sha256`` of the content, ``video_id`` (:func:`video_id_for` of it, derived when left 0; a row read
    back without its hash gives the id alone) and ``size_bytes``.
    Stream (:func:`app.video.reader.probe`): ``fps`` (> 0), ``frame_count`` (the container's, may be off by a
    frame or two), ``width`` and ``height`` in pixels, ``fourcc`` (``MJPG``, ``h264``); 0 (or "") until the file
    is probed, stored as NULL. ``frames_decoded``: frames the analysis actually decoded.
    Processing: ``model_sha256`` and ``config_hash``, what its tracks depend on; ``analytics_hash``, what its
    events depend on besides (camera file, analytics settings); ``owner_pid``/``owner_host``, the process that
    claims it (None: the calling process).
    """

    path: Path
    video_id: int = 0
    camera_id: str = ""
    recorded_at: datetime | None = None
    start_source: str = ""
    sha256: str = ""
    size_bytes: int | None = None
    fps: float = 0.0
    frame_count: int = 0
    width: int = 0
    height: int = 0
    fourcc: str = ""
    frames_decoded: int | None = None
    model_sha256: str = ""
    config_hash: str = ""
    analytics_hash: str = ""
    owner_pid: int | None = None
    owner_host: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        if not self.video_id and self.sha256:
            object.__setattr__(self, "video_id", video_id_for(self.sha256))
        moment = self.recorded_at
        if moment is not None and moment.tzinfo is not None:
            object.__setattr__(self, "recorded_at", moment.astimezone(UTC).replace(tzinfo=None))

    @property
    def duration_s(self) -> float:
        """``frame_count / fps`` of a probed video (ValueError before it is probed)."""
        if not self.fps:
            raise ValueError(f"{self.path}: not probed yet, its duration is unknown")
        return self.frame_count / self.fps

    @property
    def start(self) -> datetime:
        """``recorded_at``, which every video past planning has (ValueError before)."""
        if self.recorded_at is None:
            raise ValueError(f"{self.path}: its recording start is not known yet")
        return self.recorded_at

    def with_stream(self, other: Video) -> Video:
        """A copy with the stream facts of ``other`` (the same file probed, or a shard's video)."""
        return replace(self, **{name: getattr(other, name) for name in STREAM_FACTS})
