"""The worker side of every executor: one claimed video in, one result shard in staging out.

:func:`run_video_task` is what the driver runs inline, what a local process pool runs and what a Ray task runs,
so a video's rows are the same whoever computes them. It never opens the database; the driver ingests the shard.
Models are loaded once per worker process (:data:`_SOURCES`, keyed by the weights' sha256 and device).
"""

from __future__ import annotations

import errno
import hashlib
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from app.analytics.events import VideoEvents
from app.analytics.zones import CameraZones
from app.config import JobConfig
from app.errors import InputFormatError, VideoError, WeightsError
from app.job.event_rows import event_tables
from app.job.shards import ShardKey, ShardWriter
from app.job.video_pipeline import DetectorSource, analyse_video, load_embedder, load_type_classifier
from app.store.manifest import VideoRecord
from app.store.results import result_tables
from app.values import TrackPoints, TrackSummary
from app.video.reader import probe
from app.video.start_time import check_recording_end

if TYPE_CHECKING:
    from app.classify.classifier import TypeClassifier
    from app.track.embedder import Embedder


@dataclass(frozen=True)
class VideoTask:
    """One claimed video: its ``videos`` row (with model and config hashes), the job config and its zones."""

    record: VideoRecord
    config: JobConfig
    zones: CameraZones | None
    staging: str
    progress: bool = False
    torch_threads: int | None = None
    """Threads torch may use in this worker (cores // workers), None to leave it alone."""

    @property
    def key(self) -> ShardKey:
        """The shard's key: content, model, and both hashes (its events follow the camera file of this run)."""
        both = hashlib.sha256(f"{self.record.config_hash}:{self.record.analytics_hash}".encode()).hexdigest()
        return ShardKey(self.record.sha256, both, self.record.model_sha256)


@dataclass(frozen=True)
class TaskOutcome:
    """What a worker did with a video: the shard it wrote (``location``), or why the video fails (``error``)."""

    video_id: int
    location: str = ""
    error: str = ""
    trace: str = ""
    """Traceback of an internal error (a bug), for the driver's log."""
    worker: str = ""
    disk_full: bool = False
    """The shard could not be written for lack of space: the run stops (no other video would fare better)."""


_SOURCES: dict[tuple, DetectorSource] = {}
_EMBEDDERS: dict[tuple, Embedder | None] = {}
_CLASSIFIERS: dict[str, TypeClassifier | None] = {}


def _source_key(config: JobConfig, model_sha256: str) -> tuple:
    det = config.detector
    return (str(det.weights), str(det.detections_dir), det.device, model_sha256 if det.weights else "")


def _embedder_key(config: JobConfig) -> tuple:
    return (config.tracker.appearance.reid, str(config.tracker.appearance.reid_weights), config.detector.device)


def prime_worker_cache(
    config: JobConfig, source: DetectorSource, embedder: Embedder | None, classifier: TypeClassifier | None
) -> None:
    """Let tasks run in this process (the inline executor) reuse the models the driver already loaded."""
    _SOURCES[_source_key(config, source.model_sha256)] = source
    _EMBEDDERS[_embedder_key(config)] = embedder
    _CLASSIFIERS[str(config.classifier.type_classifier)] = classifier


def _models(task: VideoTask) -> tuple[DetectorSource, Embedder | None]:
    key = _source_key(task.config, task.record.model_sha256)
    if key not in _SOURCES:
        _SOURCES[key] = DetectorSource(task.config)
    ekey = _embedder_key(task.config)
    if ekey not in _EMBEDDERS:
        _EMBEDDERS[ekey] = load_embedder(task.config)
    return _SOURCES[key], _EMBEDDERS[ekey]


def set_torch_threads(threads: int | None) -> None:
    """Cap torch's intra-op threads so that workers x threads stays within the cores."""
    torch = sys.modules.get("torch")  # a worker that never loaded torch (precomputed detections) has none to cap
    if threads is not None and torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def run_video_task(task: VideoTask) -> TaskOutcome:
    """Analyse one video and write its result shard; a video that cannot be processed returns its error.

    Errors of the video (unreadable, no detections, weights) and bugs end in ``error``, never in an exception,
    so an executor retries only when the worker itself died.
    """
    record = task.record
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        source, embedder = _models(task)
        set_torch_threads(task.torch_threads)
        detector = source.for_video(Path(record.path))
        if detector.model_sha256 != record.model_sha256:
            raise WeightsError(
                f"{record.path}: the detector changed while the run was going ({detector.model_sha256[:12]})"
            )
        started = time.perf_counter()
        info = probe(record.path)
        check_recording_end(Path(record.path), record.recorded_at, info.duration_s)
        classifier_key = str(task.config.classifier.type_classifier)
        if classifier_key not in _CLASSIFIERS:
            _CLASSIFIERS[classifier_key] = load_type_classifier(task.config)
        shard = ShardWriter(task.staging, task.key)
        tables_s = 0.0

        def store(points: TrackPoints, summary: TrackSummary, events: VideoEvents | None) -> None:
            nonlocal tables_s
            tick = time.perf_counter()
            rows = event_tables(record.video_id, record.recorded_at, events) if events else {}
            shard.append(result_tables(record, summary, points, rows))
            tables_s += time.perf_counter() - tick

        try:
            result = analyse_video(
                Path(record.path),
                info,
                detector,
                task.config,
                task.zones,
                embedder,
                task.progress,
                _CLASSIFIERS[classifier_key],
                sink=store,
            )
            manifest = {
                "video": {"video_id": record.video_id, "path": record.path, "camera_id": record.camera_id},
                "info": {"fps": info.fps, "frame_count": info.frame_count, "width": info.width, "height": info.height},
                "frames_decoded": result.frames_processed,
                "seconds": {**result.seconds, "tables": tables_s, "wall": time.perf_counter() - started},
                "worker": worker,
            }
            location = shard.close(manifest)
        except BaseException:
            shard.abort()
            raise
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            return _internal_error(record.video_id, exc, worker)
        error = f"{task.staging}: no space left on device for the result shard of {record.path}"
        return TaskOutcome(record.video_id, error=error, worker=worker, disk_full=True)
    except (VideoError, InputFormatError, WeightsError) as exc:
        return TaskOutcome(record.video_id, error=str(exc), worker=worker)
    except Exception as exc:  # noqa: BLE001 - a bug shown by one video fails that video, not the night
        return _internal_error(record.video_id, exc, worker)
    return TaskOutcome(record.video_id, location=location, worker=worker)


def _internal_error(video_id: int, exc: Exception, worker: str) -> TaskOutcome:
    return TaskOutcome(
        video_id, error=f"internal error: {type(exc).__name__}: {exc}", trace=traceback.format_exc(), worker=worker
    )
