"""The job: wires the stages for a batch of videos.

:func:`app.video_analysis.analyse_video` computes everything a video yields without touching the database;
``process_videos`` claims each discovered video and hands it to an executor (:mod:`app.executors`: this
process, local worker processes, or Ray), which turns it into an immutable result shard in staging
(:mod:`app.store.shards`); this process alone ingests each shard into ``store`` in one transaction, so a
video's rows appear all at once or not at all, are the same whoever computed them, and a video that fails
leaves none. Shards a killed run left finished in staging are ingested by the next run without recomputing.

A batch run never loses nor doubles data:

- before anything is written, the job file, paths, camera files and weights are checked (exit 2, file untouched);
- each video is keyed by its content hash and claimed in one transaction (``store.manifest.claim_video``): done
  with the same model and config is skipped, one another live run is processing is left to it (``busy``), any
  other is processed and replaces its previous rows at once; older contents of the same path are superseded;
- a video fails alone (unreadable, truncated, corrupt, unsupported codec, bad sidecar, no detections, or a bug),
  with its error stored and no rows; the run's exit code is then 1;
- SIGINT/SIGTERM stop after the current video, a second one aborts it, giving back its claim (a reprocessed
  video keeps its previous result); the run is recorded ``interrupted`` and exits 128 + signal;
- SIGKILL or a crash leaves at most a claim, which the next run turns into a failed row (no rows) and redoes.
"""

from __future__ import annotations

import hashlib
import os
import re
import signal
import socket
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from tqdm import tqdm

from app import __version__
from app.analytics.zones import CameraZones, find_camera_zones, zones_hash
from app.config import JobConfig, check_paths
from app.errors import ConfigError, DatabaseError, InputFormatError, VideoError, WeightsError
from app.files import file_sha256
from app.interrupts import Interrupts, RunAborted
from app.executors import ScaleConfig, make_executor
from app.executors.task import TaskOutcome, VideoTask, prime_worker_cache, stream_info
from app.store.database import Database, VideoRecord, video_id_for
from app.store.shards import Shard, ShardKey, delete_shard, read_shard, remove_stale_temporaries
from app.video.start_time import VideoOrigin, video_origin
from app.video_analysis import DetectorSource, load_embedder


@dataclass
class VideoOutcome:
    """What a run did with one video. ``error`` says why it failed, or who holds a busy one."""

    path: Path
    status: str  # done | skipped (done before, same model and config) | busy (another run has it) | failed
    tracks: int = 0
    frames: int = 0
    wall_s: float = 0.0
    error: str = ""
    resumed: bool = False
    """Done from a result shard an earlier, killed run had finished in staging (not recomputed)."""
    seconds: dict[str, float] = field(default_factory=dict)
    """Wall seconds per stage of a done video: the worker's (:class:`app.video_analysis.VideoResult`, plus
    ``tables``: building its Arrow tables, and ``wall``: the whole task) and ``database``: storing them."""


@dataclass
class RunReport:
    """A run's outcomes; ``interrupted_by`` is the signal that stopped it before every video was handled."""

    run_id: int
    outcomes: list[VideoOutcome]
    interrupted_by: int | None = None
    planned: int = 0
    """Videos the run found; ``planned - len(outcomes)`` were left for the next run when interrupted."""

    def count(self, *statuses: str) -> int:
        return sum(o.status in statuses for o in self.outcomes)

    def stage_seconds(self) -> dict[str, float]:
        """Seconds per stage summed over the videos done (see :attr:`VideoOutcome.seconds`)."""
        total: dict[str, float] = {}
        for outcome in self.outcomes:
            for stage, seconds in outcome.seconds.items():
                total[stage] = total.get(stage, 0.0) + seconds
        return total

    @property
    def failed(self) -> int:
        return self.count("failed")

    @property
    def status(self) -> str:
        """The run's status in the ``runs`` table: ok, failed (some video failed) or interrupted."""
        return "interrupted" if self.interrupted_by else "failed" if self.failed else "ok"

    @property
    def exit_code(self) -> int:
        """0 ok, 1 some video failed, 128 + signal (130 SIGINT, 143 SIGTERM) when stopped early."""
        if self.interrupted_by:
            return 128 + int(self.interrupted_by)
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


def _owner_alive(pid: int, host: str) -> bool:
    """Whether the process that claimed a video may still run (used on claims of other processes only)."""
    if host != socket.gethostname():
        return True  # another machine's run: not ours to judge
    if pid == os.getpid():
        return False  # our pid on a claim we did not make: a dead run's pid, reused
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_CAMERA_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")
"""Camera ids name files (``zones/<camera>.yaml``): no separators, no leading dot."""


@dataclass(frozen=True)
class _PlannedVideo:
    """A discovered video with its camera and zones, or why it fails before it is opened."""

    path: Path
    origin: VideoOrigin | None
    zones: CameraZones | None
    problem: str = ""


def _plan_videos(config: JobConfig, videos: list[Path]) -> list[_PlannedVideo]:
    """Camera, start time and zones of every video, before anything is written.

    A bad camera file is the job's configuration: it raises ConfigError, so the run stops before touching the
    database. A bad sidecar or file name belongs to one video, which then fails alone.
    """
    zones_of: dict[str, CameraZones | None] = {}
    planned = []
    for path in videos:
        try:
            origin = video_origin(path, config.inputs)
        except (ConfigError, VideoError) as exc:
            planned.append(_PlannedVideo(path, None, None, str(exc)))
            continue
        if not _CAMERA_ID.fullmatch(origin.camera_id):
            problem = f"{path}: camera id {origin.camera_id!r} is not a valid name (letters, digits, '_', '-', '.')"
            planned.append(_PlannedVideo(path, None, None, problem))
            continue
        if origin.camera_id not in zones_of:
            zones_of[origin.camera_id] = (
                find_camera_zones(config.zones_dir, origin.camera_id) if config.zones_dir else None
            )
        planned.append(_PlannedVideo(path, origin, zones_of[origin.camera_id]))
    return planned


def process_videos(
    config: JobConfig,
    paths: list[Path],
    argv: list[str],
    progress: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
    on_outcome: Callable[[VideoOutcome], None] | None = None,
    scale: ScaleConfig | None = None,
) -> RunReport:
    """Process every video under ``paths`` into ``config.database``; one transaction per video.

    Everything the job file and camera files can get wrong is checked before the database is opened, so a
    configuration error (ConfigError, WeightsError) leaves the file untouched. Each video then fails alone.
    SIGINT or SIGTERM stops the run after the videos in flight, a second one aborts them (:mod:`app.interrupts`);
    the run is recorded as ``interrupted`` and :attr:`RunReport.exit_code` is 130 or 143.
    ``scale`` says who computes the videos (:mod:`app.executors`): whoever does, each video becomes a result
    shard in staging that this process alone ingests, so the rows are the same. A shard an earlier run finished
    but did not ingest (it was killed) is ingested without recomputing.
    ``on_outcome`` is called after each video (for progress reports and benchmarks).
    """
    scale = scale or getattr(config, "scale", None) or ScaleConfig()
    check_paths(config)
    videos = discover_videos(paths or list(config.inputs.folders), config.inputs.patterns, config.inputs.recursive)
    if not videos:
        folders = ", ".join(map(str, paths or config.inputs.folders)) or "(no input folder)"
        raise ConfigError(f"no video matching {', '.join(config.inputs.patterns)} under {folders}")
    planned = _plan_videos(config, videos)
    try:
        source = DetectorSource(config)
    except WeightsError as exc:
        raise WeightsError(f"{config.source}: detector.weights: {exc}") from exc
    try:
        embedder = load_embedder(config)
    except WeightsError as exc:
        raise WeightsError(f"{config.source}: tracker.reid_weights: {exc}") from exc
    staging = scale.staging or f"{Path(config.database).resolve()}.staging"
    uses_gpu = config.detector.detections_dir is None and str(config.detector.device).startswith("cuda")
    executor = make_executor(scale, uses_gpu)
    prime_worker_cache(config, source, embedder, source.model_sha256)
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s)
    try:
        with Interrupts(log) as interrupts:
            with interrupts.shielded():
                db.ensure_schema()
                _clean_up_dead_runs(db, log)
                remove_stale_temporaries(staging, _owner_alive)
                run_id = db.begin_run(argv, config.to_json(), __version__)
            job = _BatchRun(config, db, run_id, source, staging, interrupts, progress, log)
            outcomes: list[VideoOutcome] = []

            def handled(outcome: VideoOutcome) -> None:
                outcomes.append(outcome)
                bar.update(1)
                if on_outcome is not None:
                    on_outcome(outcome)

            bar = tqdm(total=len(planned), desc="videos", unit="video", disable=not progress or len(planned) < 2)
            try:
                interrupts.check()
                job.run(planned, executor, handled)
            except (RunAborted, KeyboardInterrupt) as exc:
                interrupts.signum = interrupts.signum or getattr(exc, "signum", signal.SIGINT)
            except BaseException:
                _finish_quietly(db, run_id, outcomes, interrupts)
                raise
            finally:
                bar.close()
            stopped_early = len(outcomes) < len(planned)
            report = RunReport(run_id, outcomes, interrupts.signum if stopped_early else None, len(planned))
            with interrupts.shielded():
                db.finish_run(
                    run_id, report.status, report.count("done"), report.failed, report.count("skipped", "busy")
                )
    finally:
        executor.close(cancel=True)
    _remove_if_empty(staging)
    return report


def _remove_if_empty(staging: str) -> None:
    if "://" not in staging:
        try:
            os.rmdir(staging)
        except OSError:
            pass


def _clean_up_dead_runs(db: Database, log: Callable[[str], None]) -> None:
    """Fail the half-processed videos of runs whose process died (SIGKILL, power loss) and close those runs."""
    cleaned = db.cleanup_dead_runs(_owner_alive)
    if cleaned:
        log(f"cleaned up {len(cleaned)} video(s) left half-processed by a dead run")


def _finish_quietly(db: Database, run_id: int, outcomes: list[VideoOutcome], interrupts: Interrupts) -> None:
    """Record a run that ends on an error as failed, if the database still lets us (the error is raised anyway)."""
    report = RunReport(run_id, outcomes)
    try:
        with interrupts.shielded():
            db.finish_run(run_id, "failed", report.count("done"), report.failed, report.count("skipped", "busy"))
    except Exception:  # noqa: BLE001 - the original error is the one to report
        pass


@dataclass
class _Claimed:
    """A video this run claimed and hands to the executor."""

    item: _PlannedVideo
    record: VideoRecord
    previous: dict | None
    started: float

    @property
    def key(self) -> ShardKey:
        return ShardKey(self.record.sha256, self.record.config_hash, self.record.model_sha256)


class _BatchRun:
    """One run's per-video work: hash and claim, hand to the executor, ingest the shard it writes; every way a
    video can fail ends in its row."""

    def __init__(
        self,
        config: JobConfig,
        db: Database,
        run_id: int,
        source: DetectorSource,
        staging: str,
        interrupts: Interrupts,
        progress: bool,
        log: Callable[[str], None],
    ) -> None:
        self.config = config
        self.db = db
        self.run_id = run_id
        self.source = source
        self.staging = staging
        self.interrupts = interrupts
        self.progress = progress
        self.log = log
        self._cameras_stored: set[tuple] = set()

    def run(self, planned: list[_PlannedVideo], executor, handled: Callable[[VideoOutcome], None]) -> None:
        """Claim videos while the executor has room, ingest each shard as it lands, until all are handled.

        A stop request lets the videos in flight finish; an abort (or any error) gives back their claims.
        """
        pending = deque(planned)
        in_flight: dict[int, _Claimed] = {}
        try:
            while True:
                while pending and len(in_flight) < executor.capacity and not self.interrupts.stop_requested:
                    started = time.perf_counter()
                    claimed = self._claim(pending.popleft())
                    if isinstance(claimed, VideoOutcome):
                        handled(_timed(claimed, started))
                        continue
                    shard = read_shard(self.staging, claimed.key)
                    if shard is not None:  # finished by a run that died before ingesting it
                        in_flight[claimed.record.video_id] = claimed
                        outcome = self._ingest(claimed, shard, resumed=True)
                        del in_flight[claimed.record.video_id]
                        handled(_timed(outcome, started))
                        continue
                    in_flight[claimed.record.video_id] = claimed
                    self.interrupts.check()
                    executor.submit(VideoTask(claimed.record, self.config, claimed.item.zones, self.staging, self.progress))
                if not in_flight:
                    return
                for result in executor.wait_any():
                    claimed = in_flight[result.video_id]
                    outcome = self._finish(claimed, result)
                    del in_flight[result.video_id]
                    handled(_timed(outcome, claimed.started))
        except DatabaseError:
            self._release_all(in_flight, "interrupted: the database became unavailable mid-video")
            raise
        except BaseException as exc:  # the second SIGINT/SIGTERM, Ctrl-C, or a bug of the driver
            signum = getattr(exc, "signum", signal.SIGINT)
            self._release_all(
                in_flight,
                f"interrupted: {signal.Signals(signum).name} stopped run {self.run_id} before this video was stored",
            )
            raise

    def _claim(self, item: _PlannedVideo) -> _Claimed | VideoOutcome:
        path = item.path
        started = time.perf_counter()
        try:
            sha256 = file_sha256(path)
        except FileNotFoundError:
            return VideoOutcome(path, "failed", error=f"{path}: vanished before it could be read")
        except OSError as exc:
            # No content hash to key it by: keyed by its path instead, until it can be read.
            return self._fail_unclaimed(item, _path_key(path), f"{path}: cannot read: {exc.strerror or exc}")
        if item.problem:
            return self._fail_unclaimed(item, sha256, item.problem)
        try:
            detector = self.source.for_video(path)
        except InputFormatError as exc:
            return self._fail_unclaimed(item, sha256, str(exc))
        zones = item.zones
        config_hash = self.config.processing_hash(zones_hash(zones) if zones else "")
        record = _video_record(item, sha256, config_hash, detector.model_sha256)
        with self.interrupts.shielded():
            claim = self.db.claim_video(record, self.run_id, self.config.force, _owner_alive)
        if claim.decision == "skip":
            return VideoOutcome(path, "skipped")
        if claim.decision == "busy":
            held = claim.previous or {}
            return VideoOutcome(
                path,
                "busy",
                error=f"being processed by pid {held.get('owner_pid')} on {held.get('owner_host')} "
                f"(run {held.get('run_id')})",
            )
        return _Claimed(item, record, claim.previous, started)

    def _finish(self, claimed: _Claimed, result: TaskOutcome) -> VideoOutcome:
        if result.error:
            if result.trace:
                self.log(f"{claimed.record.path}: internal error, this video fails alone:\n{result.trace}")
            return self._fail_claimed(claimed.record, result.error)
        shard = read_shard(self.staging, claimed.key)
        if shard is None:
            return self._fail_claimed(claimed.record, f"{claimed.record.path}: its result shard vanished from staging")
        return self._ingest(claimed, shard)

    def _ingest(self, claimed: _Claimed, shard: Shard, resumed: bool = False) -> VideoOutcome:
        """Store a shard's rows in one transaction, then drop the shard."""
        info = stream_info(shard.manifest)
        record = claimed.record.with_info(info).with_frames_decoded(shard.manifest["frames_decoded"])
        origin, zones = claimed.item.origin, claimed.item.zones
        try:
            with self.interrupts.shielded():
                camera = (origin.camera_id, record.width, record.height, zones_hash(zones) if zones else None)
                if zones is not None and camera not in self._cameras_stored:
                    self.db.upsert_camera(*camera, zones.to_rows(), name=zones.name)
                    self._cameras_stored.add(camera)
                stored = time.perf_counter()
                self.db.write_video_tables(record, shard.tables, self.run_id)
                seconds = {**shard.manifest.get("seconds", {}), "database": time.perf_counter() - stored}
        except ValueError as exc:  # a shard that does not fit the schema: recompute it next time
            delete_shard(shard.location, self.staging)
            return self._fail_claimed(record, f"internal error: unusable result shard: {exc}")
        delete_shard(shard.location, self.staging)
        tracks = shard.tables["tracks"].num_rows if "tracks" in shard.tables else 0
        frames = record.frames_decoded or 0
        return VideoOutcome(Path(record.path), "done", tracks=tracks, frames=frames, resumed=resumed, seconds=seconds)

    def _fail_claimed(self, record: VideoRecord, error: str) -> VideoOutcome:
        with self.interrupts.shielded():
            self.db.mark_failed(record.video_id, error, self.run_id)
        return VideoOutcome(Path(record.path), "failed", error=error)

    def _fail_unclaimed(self, item: _PlannedVideo, sha256: str, error: str) -> VideoOutcome:
        """Record a failure found before the video was claimed; a done result stays (the rerun may be wrong)."""
        with self.interrupts.shielded():
            known = self.db.lookup_video(sha256)
            if known is None or known["status"] != "done":
                record = _video_record(item, sha256, "", "", self.config.inputs.default_camera)
                self.db.mark_failed_new(record, error, self.run_id)
        return VideoOutcome(item.path, "failed", error=error)

    def _release_all(self, in_flight: dict[int, _Claimed], error: str) -> None:
        for claimed in in_flight.values():
            self._release(claimed.record, claimed.previous, error)

    def _release(self, record: VideoRecord, previous: dict | None, error: str) -> None:
        try:
            with self.interrupts.shielded():
                self.db.release_video(record, previous, error, self.run_id)
        except Exception as exc:  # noqa: BLE001 - the next run's cleanup_stale finishes the job
            self.log(f"{record.path}: could not release the claim ({exc}); the next run will clean it up")


def _timed(outcome: VideoOutcome, started: float) -> VideoOutcome:
    outcome.wall_s = time.perf_counter() - started
    return outcome


def _path_key(path: Path) -> str:
    """Stand-in for the content hash of a file that cannot be read, stable across runs for the same path."""
    return hashlib.sha256(b"unreadable file at " + str(path).encode()).hexdigest()


def _video_record(
    item: _PlannedVideo, sha256: str, config_hash: str, model_sha256: str, default_camera: str = "default"
) -> VideoRecord:
    """The videos row of ``item``; a video without an origin (it failed early) gets ``default_camera``."""
    try:
        stat = item.path.stat()
        size, mtime = stat.st_size, stat.st_mtime
    except OSError:
        size, mtime = None, 0.0
    if item.origin is not None:
        camera_id, recorded_at, start_source = item.origin.camera_id, item.origin.recorded_at, item.origin.start_source
    else:
        camera_id = default_camera
        recorded_at = datetime.fromtimestamp(mtime, tz=timezone.utc).replace(tzinfo=None)
        start_source = "unknown"
    return VideoRecord(
        video_id=video_id_for(sha256),
        camera_id=camera_id,
        path=str(item.path),
        sha256=sha256,
        size_bytes=size,
        recorded_at=recorded_at,
        start_source=start_source,
        model_sha256=model_sha256,
        config_hash=config_hash,
        owner_pid=os.getpid(),
        owner_host=socket.gethostname(),
    )


def job_status(config: JobConfig, paths: list[Path], max_pending: int = 20) -> dict[str, Any]:
    """What ``traffic-job db status`` shows: the database's summary and, when input folders are known (``paths``
    or the job's ``input.folders``), the files there that are not in the database yet.

    A file counts as known when a videos row has its path and size; a file moved after it was processed
    shows as pending until a run hashes it and finds it done.
    """
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s)
    summary = db.status_summary()
    folders = list(paths) or list(config.inputs.folders)
    summary["pending"] = None
    summary["pending_files"] = []
    if folders:
        found = discover_videos(folders, config.inputs.patterns, config.inputs.recursive)
        known = {(row["path"], row["size_bytes"]) for row in db.video_files()}
        pending = []
        for path in found:
            try:
                size = path.stat().st_size
            except OSError:
                continue
            if (str(path), size) not in known:
                pending.append(str(path))
        summary["pending"] = len(pending)
        summary["pending_files"] = pending[:max_pending]
    return summary
