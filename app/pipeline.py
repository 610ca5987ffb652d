"""The job: wires the stages for one video (decode -> detect -> track -> events) and for a batch of videos.

``analyse_video`` computes everything a video yields without touching the database; ``process_videos`` runs it
for each discovered video and hands each result to ``store`` in one transaction, so a video's rows appear all
at once or not at all, and a video that fails leaves none.
"""

from __future__ import annotations

import hashlib
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from tqdm import tqdm

from app import __version__
from app.analytics.events import VideoEvents, compute_events
from app.analytics.zones import CameraZones, find_camera_zones, zones_hash
from app.config import JobConfig, check_paths
from app.detect.precomputed import PrecomputedDetections, find_detection_file
from app.errors import ConfigError, InputFormatError, TrafficJobError, VideoError, WeightsError
from app.store.database import Database, VideoRecord
from app.track.embedder import Embedder
from app.track.tracker import Tracker
from app.types import Detections, Frame, TrackPoints, TrackSummary
from app.video.reader import VideoInfo, probe, read_frames
from app.video.start_time import VideoOrigin, video_origin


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


@dataclass
class VideoOutcome:
    path: Path
    status: str  # done | skipped | failed
    tracks: int = 0
    frames: int = 0
    wall_s: float = 0.0
    error: str = ""


@dataclass
class RunReport:
    run_id: int
    outcomes: list[VideoOutcome]

    @property
    def failed(self) -> int:
        return sum(o.status == "failed" for o in self.outcomes)

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


def discover_videos(paths: Iterable[Path], patterns: tuple[str, ...], recursive: bool) -> list[Path]:
    """Video files named on the command line, and those matching ``patterns`` under named folders."""
    found: list[Path] = []
    for path in paths:
        path = Path(path)
        if path.is_dir():
            for pattern in patterns:
                found.extend(path.rglob(pattern) if recursive else path.glob(pattern))
        elif path.exists():
            found.append(path)
        else:
            raise ConfigError(f"{path}: no such file or folder")
    unique = sorted({p.resolve() for p in found if p.is_file()})
    return unique


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
    seconds = {"detect": 0.0, "track": 0.0, "decode": 0.0, "analytics": 0.0}
    frames = read_frames(
        record.path, sample_fps=config.video.sample_fps, keep_partial=config.video.keep_partial, prefetch=4
    )
    expected = info.frame_count
    if config.video.sample_fps and info.fps > config.video.sample_fps:
        expected = int(info.frame_count * config.video.sample_fps / info.fps) + 1
    bar = tqdm(total=expected, desc=Path(record.path).name, unit="frame", leave=False, disable=not progress)
    n_frames = 0
    last_t = 0.0
    tick = time.perf_counter()
    for batch in _batches(frames, config.detector.batch_size):
        now = time.perf_counter()
        seconds["decode"] += now - tick
        detections = detector.detect_frames(batch)
        tick = time.perf_counter()
        seconds["detect"] += tick - now
        for frame, dets in zip(batch, detections):
            tracker.update(dets, frame.index, frame.t_seconds, frame.image)
        now = time.perf_counter()
        seconds["track"] += now - tick
        tick = now
        n_frames += len(batch)
        last_t = batch[-1].t_seconds
        bar.update(len(batch))
    bar.close()
    if n_frames == 0:
        raise VideoError(f"{record.path}: no frame could be decoded")
    points, summary = tracker.finish()
    tick = time.perf_counter()
    events = None
    if zones is not None:
        events = compute_events(points, summary, zones, config.analytics, last_t, frame_size=(info.width, info.height))
    seconds["analytics"] = time.perf_counter() - tick
    return VideoResult(record, summary, points, events, n_frames, seconds)


class _DetectorSource:
    """Gives each video its detector: the loaded model, or the video's own precomputed det file."""

    def __init__(self, config: JobConfig) -> None:
        self.config = config
        self._model = None
        if config.detector.detections_dir is None:
            from app.detect.detector import load_detector

            self._model = _ModelFrames(load_detector(config.detector.weights, config.detector))

    def for_video(self, path: Path) -> FrameDetector:
        if self._model is not None:
            return self._model
        return PrecomputedDetections(find_detection_file(self.config.detector.detections_dir, path))


class _ModelFrames:
    """Adapts a neural detector (images in) to the FrameDetector protocol (frames in)."""

    def __init__(self, detector) -> None:
        self.detector = detector
        self.model_sha256 = detector.model_sha256

    def detect_frames(self, frames: list[Frame]) -> list[Detections]:
        return self.detector.detect([f.image for f in frames])


def _load_embedder(config: JobConfig) -> Embedder | None:
    if config.tracker.reid == "none":
        return None
    from app.reid.embedder import load_embedder

    return load_embedder(config.tracker.reid, config.tracker.reid_weights, device=config.detector.device)


def _pid_alive(pid: int, host: str) -> bool:
    if host != socket.gethostname():
        return True  # another machine's run: not ours to judge
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _camera_zones(config: JobConfig, camera_id: str, cache: dict[str, CameraZones | None]) -> CameraZones | None:
    if camera_id not in cache:
        cache[camera_id] = find_camera_zones(config.zones_dir, camera_id) if config.zones_dir else None
    return cache[camera_id]


def process_videos(
    config: JobConfig,
    paths: list[Path],
    argv: list[str],
    progress: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
) -> RunReport:
    """Process every video under ``paths`` into ``config.database``; one transaction per video."""
    check_paths(config)
    videos = discover_videos(paths or list(config.inputs.folders), config.inputs.patterns, config.inputs.recursive)
    if not videos:
        raise ConfigError(f"no video matching {', '.join(config.inputs.patterns)} under {', '.join(map(str, paths))}")
    source = _DetectorSource(config)
    embedder = _load_embedder(config)
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s)
    db.ensure_schema()
    cleaned = db.cleanup_stale(_pid_alive)
    if cleaned:
        log(f"cleaned up {len(cleaned)} video(s) left half-processed by a dead run")
    run_id = db.begin_run(argv, config.to_json(), __version__)
    zones_cache: dict[str, CameraZones | None] = {}
    outcomes: list[VideoOutcome] = []
    for path in tqdm(videos, desc="videos", unit="video", disable=not progress or len(videos) < 2):
        started = time.perf_counter()
        try:
            outcome = _process_one(path, config, source, embedder, db, run_id, zones_cache, progress)
        except (VideoError, InputFormatError, WeightsError) as exc:
            outcome = VideoOutcome(path, "failed", error=str(exc))
        except TrafficJobError:
            raise
        outcome.wall_s = time.perf_counter() - started
        outcomes.append(outcome)
    ok = sum(o.status == "done" for o in outcomes)
    skipped = sum(o.status == "skipped" for o in outcomes)
    failed = len(outcomes) - ok - skipped
    db.finish_run(run_id, "failed" if failed else "ok", ok, failed, skipped)
    return RunReport(run_id, outcomes)


def _process_one(
    path: Path,
    config: JobConfig,
    source: _DetectorSource,
    embedder: Embedder | None,
    db: Database,
    run_id: int,
    zones_cache: dict[str, CameraZones | None],
    progress: bool,
) -> VideoOutcome:
    sha256 = file_sha256(path)
    origin: VideoOrigin = video_origin(path, config.inputs)
    zones = _camera_zones(config, origin.camera_id, zones_cache)
    config_hash = config.processing_hash(zones_hash(zones) if zones else "")
    video_id = db.video_id_for(sha256)
    try:
        detector = source.for_video(path)
    except InputFormatError as exc:
        db.mark_failed_new(_bare_record(path, sha256, video_id, origin, config_hash), str(exc), run_id)
        raise
    previous = db.lookup_video(sha256)
    if (
        not config.force
        and previous is not None
        and previous["status"] == "done"
        and previous["model_sha256"] == detector.model_sha256
        and previous["config_hash"] == config_hash
    ):
        return VideoOutcome(path, "skipped")
    record = _bare_record(path, sha256, video_id, origin, config_hash, detector.model_sha256)
    db.mark_processing(record, run_id)
    try:
        info = probe(path)
        record = record.with_info(info)
        result = analyse_video(record, info, detector, config, zones, embedder, progress)
        record = record.with_frames_decoded(result.frames_processed)
        if zones is not None:
            db.upsert_camera(
                origin.camera_id, info.width, info.height, zones_hash(zones), zones.to_rows(), name=zones.name
            )
        db.write_video_result(
            record,
            result.summary,
            result.points,
            result.events.to_arrow(origin.recorded_at, video_id) if result.events else {},
            run_id,
        )
    except (VideoError, InputFormatError) as exc:
        db.mark_failed(video_id, str(exc), run_id)
        raise
    except BaseException as exc:
        # Ctrl-C or a bug: no residue of this video stays behind.
        db.mark_failed(video_id, f"aborted: {type(exc).__name__}: {exc}", run_id)
        raise
    return VideoOutcome(path, "done", tracks=len(result.summary), frames=result.frames_processed)


def _bare_record(
    path: Path, sha256: str, video_id: int, origin: VideoOrigin, config_hash: str, model_sha256: str = ""
) -> VideoRecord:
    return VideoRecord(
        video_id=video_id,
        camera_id=origin.camera_id,
        path=str(path),
        sha256=sha256,
        size_bytes=path.stat().st_size,
        recorded_at=origin.recorded_at,
        start_source=origin.start_source,
        model_sha256=model_sha256,
        config_hash=config_hash,
        owner_pid=os.getpid(),
        owner_host=socket.gethostname(),
    )
