"""One video through the stages: decode -> detect -> track -> events, without touching the database.

:func:`analyse_video` is what :mod:`app.pipeline` runs for each video of a batch; :class:`DetectorSource` gives
each video its detector (the loaded model, or the video's precomputed det file) and :func:`load_embedder` the
tracker's appearance model.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from tqdm import tqdm

from app.analytics.events import VideoEvents, compute_events
from app.analytics.zones import CameraZones
from app.config import JobConfig
from app.detect.precomputed import PrecomputedDetections, find_detection_file
from app.errors import VideoError
from app.stage_clock import StageClock
from app.store.database import VideoRecord
from app.track.embedder import Embedder
from app.track.tracker import Tracker
from app.types import Detections, Frame, TrackPoints, TrackSummary
from app.video.reader import VideoInfo, read_frames


class FrameDetector(Protocol):
    """What the job needs of a detector: detections for a batch of frames, and a hash of its weights."""

    model_sha256: str

    def detect_frames(self, frames: list[Frame]) -> list[Detections]: ...


@dataclass(frozen=True)
class VideoResult:
    """Everything one video yields, ready for the database."""

    record: VideoRecord
    summary: TrackSummary
    points: TrackPoints
    events: VideoEvents | None
    frames_processed: int
    seconds: dict[str, float] = field(default_factory=dict)
    """Wall seconds per stage: decode (waiting for frames), detect (= preprocess + detector + postprocess with a
    neural detector), track (= reid + tracker), analytics."""


def _batches(frames: Iterator[Frame], size: int) -> Iterator[list[Frame]]:
    batch: list[Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def analyse_video(
    record: VideoRecord,
    info: VideoInfo,
    detector: FrameDetector,
    config: JobConfig,
    zones: CameraZones | None,
    embedder: Embedder | None = None,
    progress: bool = False,
) -> VideoResult:
    """Decode, detect, track and derive events for one video. Raises VideoError when it cannot be read."""
    tracker = Tracker(config.tracker, embedder)
    detector_clock = getattr(detector, "clock", None)
    detector_before = detector_clock.snapshot() if detector_clock is not None else {}
    clock = StageClock()
    frames = read_frames(
        record.path, sample_fps=config.video.sample_fps, keep_partial=config.video.keep_partial, prefetch=4
    )
    expected = info.frame_count
    if config.video.sample_fps and info.fps > config.video.sample_fps:
        expected = int(info.frame_count * config.video.sample_fps / info.fps) + 1
    bar = tqdm(total=expected, desc=Path(record.path).name, unit="frame", leave=False, disable=not progress)
    n_frames = 0
    last_t = 0.0
    batches = _batches(frames, config.detector.batch_size)
    while True:
        with clock("decode"):  # waiting for the prefetch thread
            batch = next(batches, None)
        if batch is None:
            break
        with clock("detect"):
            detections = detector.detect_frames(batch)
        with clock("track"):
            for frame, dets in zip(batch, detections):
                tracker.update(dets, frame.index, frame.t_seconds, frame.image)
        n_frames += len(batch)
        last_t = batch[-1].t_seconds
        bar.update(len(batch))
    bar.close()
    if n_frames == 0:
        raise VideoError(f"{record.path}: no frame could be decoded")
    with clock("track"):
        points, summary = tracker.finish()
    with clock("analytics"):
        events = None
        if zones is not None:
            # The video's end as its header gives it (frame_count / fps), so `analyze` can recompute the same events.
            video_end_s = info.duration_s if not config.video.keep_partial else min(info.duration_s, last_t)
            events = compute_events(
                points, summary, zones, config.analytics, video_end_s, frame_size=(info.width, info.height)
            )
    seconds = clock.snapshot()
    if detector_clock is not None:
        seconds.update(detector_clock.since(detector_before))
    seconds["reid"] = tracker.clock.seconds.get("reid", 0.0)
    seconds["tracker"] = seconds["track"] - seconds["reid"]
    return VideoResult(record, summary, points, events, n_frames, seconds)


class DetectorSource:
    """Gives each video its detector: the loaded model, or the video's own precomputed det file."""

    def __init__(self, config: JobConfig) -> None:
        self.config = config
        self._model = None
        if config.detector.detections_dir is None:
            from app.detect.detector import load_detector

            self._model = _ModelFrames(load_detector(config.detector.weights, config.detector))

    @property
    def model_sha256(self) -> str:
        """The loaded model's weights hash; "" with precomputed detections (each det file has its own)."""
        return self._model.model_sha256 if self._model is not None else ""

    def for_video(self, path: Path) -> FrameDetector:
        if self._model is not None:
            return self._model
        return PrecomputedDetections(find_detection_file(self.config.detector.detections_dir, path))


class _ModelFrames:
    """Adapts a neural detector (images in) to the FrameDetector protocol (frames in)."""

    def __init__(self, detector) -> None:
        self.detector = detector
        self.model_sha256 = detector.model_sha256
        self.clock = detector.clock

    def detect_frames(self, frames: list[Frame]) -> list[Detections]:
        return self.detector.detect([f.image for f in frames])


def load_embedder(config: JobConfig) -> Embedder | None:
    if config.tracker.reid == "none":
        return None
    from app.reid.embedder import load_embedder

    return load_embedder(config.tracker.reid, config.tracker.reid_weights, device=config.detector.device)
