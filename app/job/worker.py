"""The worker side of every executor: one claimed video in, one result shard in staging out, and its outcome.

:func:`run_video_task` is what the driver runs inline, what a local process pool runs and what a Ray task runs,
so a video's rows are the same whoever computes them. It never opens the database; the driver ingests the shard.
Models are loaded once per worker process (:data:`_SOURCES`, keyed by the weights' sha256 and device).
"""

from __future__ import annotations

import errno
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from app.analytics.events import VideoEvents
from app.analytics.zones import CameraZones
from app.config import JobConfig
from app.errors import InputFormatError, VideoError, WeightsError
from app.job.event_rows import event_tables
from app.job.lifecycle import VideoOutcome
from app.job.shards import ShardWriter
from app.job.video_pipeline import DetectorSource, analyse_video, load_embedder, load_type_classifier
from app.store.results import result_tables
from app.values import TrackPoints, TrackSummary, Video, VideoStatus
from app.video.reader import probe
from app.video.start_time import check_recording_end

if TYPE_CHECKING:
    from app.classify.classifier import TypeClassifier
    from app.track.embedder import Embedder


@dataclass(frozen=True)
class WorkerSettings:
    """What every task of a run shares: the job config, the staging location of its shards, and how to run."""

    config: JobConfig
    staging: str
    progress: bool = False
    torch_threads: int | None = None
    """Threads torch may use in this worker (cores // workers), None to leave it alone."""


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


def _models(config: JobConfig, model_sha256: str) -> tuple[DetectorSource, Embedder | None]:
    key = _source_key(config, model_sha256)
    if key not in _SOURCES:
        _SOURCES[key] = DetectorSource(config)
    ekey = _embedder_key(config)
    if ekey not in _EMBEDDERS:
        _EMBEDDERS[ekey] = load_embedder(config)
    return _SOURCES[key], _EMBEDDERS[ekey]


def set_torch_threads(threads: int | None) -> None:
    """Cap torch's intra-op threads so that workers x threads stays within the cores."""
    torch = sys.modules.get("torch")  # a worker that never loaded torch (precomputed detections) has none to cap
    if threads is not None and torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def run_video_task(video: Video, zones: CameraZones | None, settings: WorkerSettings) -> VideoOutcome:
    """Analyse one claimed video (with the camera's ``zones``) and write its result shard; a video that cannot be
    processed returns its error.

    Errors of the video (unreadable, no detections, weights) and bugs end in a ``FAILED`` outcome, never in an
    exception, so an executor retries only when the worker itself died.
    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    config = settings.config
    try:
        source, embedder = _models(config, video.model_sha256)
        set_torch_threads(settings.torch_threads)
        detector = source.for_video(video.path)
        if detector.model_sha256 != video.model_sha256:
            raise WeightsError(
                f"{video.path}: the detector changed while the run was going ({detector.model_sha256[:12]})"
            )
        started = time.perf_counter()
        video = probe(video)
        check_recording_end(video.path, video.start, video.duration_s)
        classifier_key = str(config.classifier.type_classifier)
        if classifier_key not in _CLASSIFIERS:
            _CLASSIFIERS[classifier_key] = load_type_classifier(config)
        shard = ShardWriter(settings.staging, video)
        tables_s = 0.0

        def store(points: TrackPoints, summary: TrackSummary, events: VideoEvents | None) -> None:
            nonlocal tables_s
            tick = time.perf_counter()
            rows = event_tables(video.video_id, video.start, events) if events else {}
            shard.append(result_tables(video, summary, points, rows))
            tables_s += time.perf_counter() - tick

        try:
            outcome = analyse_video(
                video, detector, config, zones, store, embedder, settings.progress, _CLASSIFIERS[classifier_key]
            )
            seconds = {**outcome.seconds, "tables": tables_s, "wall": time.perf_counter() - started}
            shard.close(outcome.video, seconds, worker)
        except BaseException:
            shard.abort()
            raise
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            return _internal_error(video, exc, worker)
        error = f"{settings.staging}: no space left on device for the result shard of {video.path}"
        return VideoOutcome(video, VideoStatus.FAILED, error=error, worker=worker, disk_full=True)
    except (VideoError, InputFormatError, WeightsError) as exc:
        return VideoOutcome(video, VideoStatus.FAILED, error=str(exc), worker=worker)
    except Exception as exc:  # noqa: BLE001 - a bug shown by one video fails that video, not the night
        return _internal_error(video, exc, worker)
    return replace(outcome, worker=worker, seconds=seconds)


def _internal_error(video: Video, exc: Exception, worker: str) -> VideoOutcome:
    error = f"internal error: {type(exc).__name__}: {exc}"
    return VideoOutcome(video, VideoStatus.FAILED, error=error, trace=traceback.format_exc(), worker=worker)
