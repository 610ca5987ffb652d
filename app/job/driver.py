"""The driver of a batch run: claim -> compute -> ingest, for every video the plan found.

:func:`app.job.video_pipeline.analyse_video` computes everything a video yields without touching the database;
``process_videos`` claims each planned video (:mod:`app.job.plan`) and hands it to an executor
(:mod:`app.job.executors`: this process, local worker processes, or Ray), which turns it into an immutable result
shard in staging (:mod:`app.job.shards`); this process alone ingests each shard into ``store`` in one transaction, so a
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

import os
import signal
import socket
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from app import __version__
from app.camera_file import zones_hash
from app.common.files import FileHashes
from app.common.processes import owner_alive, process_token
from app.common.progress import progress as progress_bar
from app.common.progress import stderr_is_terminal
from app.config import JobConfig, check_paths
from app.detect.weights_check import check_weights_file
from app.errors import ConfigError, DatabaseError, InputFormatError, WeightsError
from app.job.cameras import store_camera
from app.job.executors import Executor, make_executor
from app.job.interrupts import Interrupts, RunAborted
from app.job.plan import PlannedVideo, discover_videos, distinct_files, path_key, plan_videos, video_record
from app.job.reanalysis import PointsPrunedError, reanalyse_video, video_frame_size
from app.job.shards import Shard, delete_shard, read_shard, remove_stale_temporaries
from app.job.video_pipeline import (
    DetectorSource,
    detection_region,
    detector_sha256,
    load_embedder,
    load_type_classifier,
)
from app.job.worker import TaskOutcome, VideoTask, prime_worker_cache
from app.store import manifest, migrate, queries, results
from app.store.database import Database
from app.store.manifest import VideoRecord


@dataclass
class VideoOutcome:
    """What a run did with one video. ``error`` says why it failed, or who holds a busy one."""

    path: Path
    status: str  # done | re-analysed (events recomputed from stored tracks) | skipped (done before, same model
    # and config) | busy (another run has it) | failed
    tracks: int = 0
    frames: int = 0
    crossings: int = 0
    """Line crossings of a re-analysed video (the others report tracks and frames)."""
    wall_s: float = 0.0
    error: str = ""
    resumed: bool = False
    """Done from a result shard an earlier, killed run had finished in staging (not recomputed)."""
    seconds: dict[str, float] = field(default_factory=dict)
    """Wall seconds per stage of a done video: the worker's (:class:`app.job.video_pipeline.VideoResult`, plus
    ``tables``: building its Arrow tables, and ``wall``: the whole task) and ``database``: storing them."""


DONE = ("done", "re-analysed")
"""Outcomes that leave a video's rows current."""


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


def process_videos(
    config: JobConfig,
    paths: list[Path],
    argv: list[str],
    progress: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
    on_outcome: Callable[[VideoOutcome], None] | None = None,
) -> RunReport:
    """Process every video under ``paths`` into ``config.database``; one transaction per video.

    Everything the job file and camera files can get wrong is checked before the database is opened, so a
    configuration error (ConfigError, WeightsError) leaves the file untouched. Each video then fails alone.
    SIGINT or SIGTERM stops the run after the videos in flight, a second one aborts them (:mod:`app.job.interrupts`);
    the run is recorded as ``interrupted`` and :attr:`RunReport.exit_code` is 130 or 143.
    ``config.scale`` says who computes the videos (:mod:`app.job.executors`): whoever does, each video becomes a
    result shard in staging that this process alone ingests, so the rows are the same. A shard an earlier run finished
    but did not ingest (it was killed) is ingested without recomputing.
    ``on_outcome`` is called after each video (for progress reports and benchmarks).
    """
    scale = config.scale
    check_paths(config)
    skipped: list[str] = []
    videos = discover_videos(
        paths or list(config.inputs.folders),
        config.inputs.patterns,
        config.inputs.recursive,
        on_skip=lambda path, reason: skipped.append(f"{path} ({reason})"),
    )
    if skipped:
        log(f"skipped {len(skipped)} path(s) that cannot be processed: {'; '.join(skipped)}")
    if not videos:
        folders = ", ".join(map(str, paths or config.inputs.folders)) or "(no input folder)"
        raise ConfigError(f"no video matching {', '.join(config.inputs.patterns)} under {folders}")
    planned, same_files = distinct_files(plan_videos(config, videos))
    for item, kept in same_files:
        log(f"{item.path}: the same file as {kept}, processed once under that name")
    _note_videos_without_camera(config, planned, log)
    if config.detector.detections_dir is None:
        try:
            check_weights_file(config.detector.weights)
        except WeightsError as exc:
            raise WeightsError(f"{config.source}: detector.weights: {exc}") from exc
    if config.classifier.type_classifier is not None:
        try:
            check_weights_file(config.classifier.type_classifier)
        except WeightsError as exc:
            raise WeightsError(f"{config.source}: classifier.type_classifier: {exc}") from exc
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s)
    hashes = FileHashes()
    if _needs_models(config, planned, hashes, db):
        _load_models(config, log)
    staging = scale.staging or f"{Path(config.database).resolve()}.staging"
    uses_gpu = config.detector.detections_dir is None and str(config.detector.device).startswith("cuda")
    executor = make_executor(scale, uses_gpu)
    finished = False
    try:
        with Interrupts(log) as interrupts:
            with interrupts.shielded():
                db.ensure_schema()
                _clean_up_dead_runs(db, log)
                remove_stale_temporaries(staging, owner_alive)
                run_id = db.run(manifest.begin_run, argv, config.to_json(), __version__, _this_process())
            job = _BatchRun(config, db, run_id, staging, interrupts, progress, log, hashes)
            outcomes: list[VideoOutcome] = []

            def handled(outcome: VideoOutcome) -> None:
                outcomes.append(outcome)
                bar.update(1)
                if job.lines:
                    log(f"[{len(outcomes)}/{len(planned)}] {outcome_line(outcome)}")
                if on_outcome is not None:
                    on_outcome(outcome)

            bar = progress_bar(len(planned), "videos", "video", progress and not job.lines and len(planned) > 1)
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
                db.run(
                    manifest.finish_run,
                    run_id,
                    report.status,
                    report.count(*DONE),
                    report.failed,
                    report.count("skipped", "busy"),
                )
            finished = not stopped_early
    finally:
        # Every video handled: let the workers exit on their own, so they release their semaphores and
        # print nothing; otherwise stop them now.
        executor.close(cancel=not finished)
    _remove_if_empty(staging)
    return report


def _needs_models(config: JobConfig, planned: list[PlannedVideo], hashes: FileHashes, db: Database) -> bool:
    """Whether some planned video may have to be detected and tracked: one the database does not hold done with
    the same model and tracking settings (every one, with ``force``). Only reads: a rerun whose videos are all
    done, or only re-analysed, never loads a model (nor imports torch). The claims decide again, per video."""
    candidates: list[tuple[str, str, str]] = []
    for item in planned:
        if item.problem:
            continue  # it fails before it is claimed
        try:
            sha256 = hashes.sha256(item.path)
            model_sha256 = detector_sha256(config, item.path, hashes.sha256)
        except (OSError, InputFormatError):
            continue  # fails alone when claimed
        region = detection_region(config, item.zones)
        fractions = region.as_tuple() if region is not None else None
        candidates.append((sha256, model_sha256, config.tracking_hash(fractions)))
    if not candidates:
        return False
    if config.force or not db.path.is_file():
        return True
    head = migrate.head_revision()
    with db.transaction() as connection:
        if migrate.current_revision(connection) != head:
            return True  # a new or not yet migrated database: nothing in it is done
        for sha256, model_sha256, config_hash in candidates:
            known = manifest.lookup_video(connection, sha256)
            done = known is not None and known["status"] == "done"
            if not (done and (known["model_sha256"], known["config_hash"]) == (model_sha256, config_hash)):
                return True
    return False


def _load_models(config: JobConfig, log: Callable[[str], None]) -> None:
    """Load the detector, embedder and type classifier once, before the database is written, so bad weights are a
    configuration error (exit 2); the inline executor's tasks then use these very models (prime_worker_cache),
    other workers load their own."""
    try:
        source = DetectorSource(config)
    except WeightsError as exc:
        raise WeightsError(f"{config.source}: detector.weights: {exc}") from exc
    if source.description:
        log(f"detector: {source.description}")
    if source.maps_van is False:
        log(
            "note: the detector has no van class and detector.van_from is not set: van counts will be zero "
            "(vans count as whatever class the model gives them; --van-from names a model class to count as van)"
        )
    try:
        embedder = load_embedder(config)
    except WeightsError as exc:
        raise WeightsError(f"{config.source}: tracker.reid_weights: {exc}") from exc
    try:
        classifier = load_type_classifier(config)
    except WeightsError as exc:
        raise WeightsError(f"{config.source}: classifier.type_classifier: {exc}") from exc
    prime_worker_cache(config, source, embedder, classifier)


def outcome_line(outcome: VideoOutcome) -> str:
    """How one video ended, as the one line a log without a terminal gets for it: its path, status, then frames,
    tracks and seconds (done), crossings (re-analysed) or the error (failed, busy)."""
    seconds = f"{outcome.wall_s:.1f} s" if outcome.wall_s >= 10 else f"{outcome.wall_s:.2f} s"
    if outcome.status == "done":
        resumed = ", from the shard a killed run left" if outcome.resumed else ""
        return f"{outcome.path}: done, {outcome.frames} frames, {outcome.tracks} tracks, {seconds}{resumed}"
    if outcome.status == "re-analysed":
        return f"{outcome.path}: re-analysed (events from stored tracks), {outcome.crossings} crossings, {seconds}"
    if outcome.status == "skipped":
        return f"{outcome.path}: skipped (done before with the same model and config), {seconds}"
    reason = outcome.error.removeprefix(f"{outcome.path}: ")  # errors name their file already
    return f"{outcome.path}: {outcome.status} after {seconds}: {reason}"


def _this_process() -> tuple[int, str, str | None]:
    """(pid, host, process token) of this run: what its claims and its runs row record as their owner."""
    return os.getpid(), socket.gethostname(), process_token(os.getpid())


def _note_videos_without_camera(config: JobConfig, planned: list[PlannedVideo], log: Callable[[str], None]) -> None:
    """Say once which videos nothing will be counted in: no camera from their name or a sidecar, so they go to
    ``input.default_camera``, which has no camera file."""
    default = config.inputs.default_camera
    lost = [
        item.path.name
        for item in planned
        if item.origin is not None and item.origin.camera_id == default and item.zones is None
    ]
    if lost:
        shown = ", ".join(lost[:5]) + (f" and {len(lost) - 5} more" if len(lost) > 5 else "")
        log(
            f"note: {len(lost)} video(s) name no camera ({shown}): they are stored under camera {default!r}, which "
            f"has no camera file, so nothing is counted in them. Name them like c010_20261212T060000.mp4 "
            f'(input.camera_pattern), or put a sidecar <video>.json with {{"camera": "c010"}} beside each'
        )


def _remove_if_empty(staging: str) -> None:
    if "://" not in staging:
        try:
            os.rmdir(staging)
        except OSError:
            pass


def _clean_up_dead_runs(db: Database, log: Callable[[str], None]) -> None:
    """Fail the half-processed videos of runs whose process died (SIGKILL, power loss) and close those runs."""
    cleaned = db.run(manifest.cleanup_dead_runs, owner_alive)
    if cleaned:
        log(f"cleaned up {len(cleaned)} video(s) left half-processed by a dead run")


def _finish_quietly(db: Database, run_id: int, outcomes: list[VideoOutcome], interrupts: Interrupts) -> None:
    """Record a run that ends on an error as failed, if the database still lets us (the error is raised anyway)."""
    report = RunReport(run_id, outcomes)
    try:
        with interrupts.shielded():
            db.run(
                manifest.finish_run,
                run_id,
                "failed",
                report.count(*DONE),
                report.failed,
                report.count("skipped", "busy"),
            )
    except Exception:  # noqa: BLE001 - the original error is the one to report
        pass


@dataclass
class _Claimed:
    """A video this run claimed: the task it hands to the executor, and what undoes the claim."""

    task: VideoTask
    previous: dict | None
    """The video's row before the claim (a done result comes back if the run is interrupted)."""
    started: float


class _BatchRun:
    """One run's per-video work: hash and claim, hand to the executor, ingest the shard it writes; every way a
    video can fail ends in its row."""

    def __init__(
        self,
        config: JobConfig,
        db: Database,
        run_id: int,
        staging: str,
        interrupts: Interrupts,
        progress: bool,
        log: Callable[[str], None],
        hashes: FileHashes | None = None,
    ) -> None:
        self.config = config
        self.hashes = hashes or FileHashes()
        self.db = db
        self.run_id = run_id
        self.staging = staging
        self.interrupts = interrupts
        self.progress = progress
        self.lines = progress and not stderr_is_terminal()
        """Progress as whole lines (stderr is no terminal): a line as each video starts and as it ends."""
        self.log = log
        self._cameras_stored: set[tuple] = set()

    def run(self, planned: list[PlannedVideo], executor: Executor, handled: Callable[[VideoOutcome], None]) -> None:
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
                    video_id = claimed.task.record.video_id
                    shard = read_shard(self.staging, claimed.task.key)
                    if shard is not None:  # finished by a run that died before ingesting it
                        in_flight[video_id] = claimed
                        outcome = self._ingest(claimed, shard, resumed=True)
                        del in_flight[video_id]
                        handled(_timed(outcome, started))
                        continue
                    in_flight[video_id] = claimed
                    self.interrupts.check()
                    if self.lines:
                        self.log(f"{claimed.task.record.path}: started (detect and track)")
                    executor.submit(claimed.task)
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

    def _claim(self, item: PlannedVideo) -> _Claimed | VideoOutcome:
        path = item.path
        started = time.perf_counter()
        try:
            sha256 = self.hashes.sha256(path)
        except FileNotFoundError:
            return VideoOutcome(path, "failed", error=f"{path}: vanished before it could be read")
        except OSError as exc:
            # No content hash to key it by: keyed by its path instead, until it can be read.
            return self._fail_unclaimed(item, path_key(path), f"{path}: cannot read: {exc.strerror or exc}")
        if item.problem:
            return self._fail_unclaimed(item, sha256, item.problem)
        try:
            model_sha256 = detector_sha256(self.config, path, self.hashes.sha256)
        except InputFormatError as exc:
            return self._fail_unclaimed(item, sha256, str(exc))
        zones = item.zones
        region = detection_region(self.config, zones)
        config_hash = self.config.tracking_hash(region.as_tuple() if region is not None else None)
        analytics_hash = self.config.analytics.rows_hash(zones_hash(zones) if zones else "")
        record = video_record(item, sha256, config_hash, model_sha256, analytics_hash=analytics_hash)
        if not self.config.force:
            reanalysed = self._reanalyse(item, record)
            if reanalysed is not None:
                return reanalysed
        with self.interrupts.shielded():
            claim = self.db.run(manifest.claim_video, record, self.run_id, self.config.force, owner_alive)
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
        task = VideoTask(record, self.config, zones, self.staging, self.progress)
        return _Claimed(task, claim.previous, started)

    def _reanalyse(self, item: PlannedVideo, record: VideoRecord) -> VideoOutcome | None:
        """Recompute the events of a video whose stored tracks are current (same model and tracking hash) but
        whose camera file or analytics settings changed, from those tracks, in one transaction; never detects.

        None when the video needs more (or nothing): not done, other tracks, or the same analytics hash.
        """
        with self.interrupts.shielded():
            known = self.db.run(manifest.lookup_video, record.sha256)
            if not (
                known is not None
                and known["status"] == "done"
                and (known["model_sha256"], known["config_hash"]) == (record.model_sha256, record.config_hash)
                and known["analytics_hash"] != record.analytics_hash
            ):
                return None
            zones = item.zones
            if zones is not None and (record.camera_id, zones_hash(zones)) not in self._cameras_stored:
                video = self.db.run(queries.stored_video, record.video_id)
                store_camera(self.db, record.camera_id, *video_frame_size(video, zones), zones)
                self._cameras_stored.add((record.camera_id, zones_hash(zones)))
            try:
                events = reanalyse_video(
                    self.db, record.video_id, zones, self.config.analytics, (record.model_sha256, record.config_hash)
                )
            except PointsPrunedError as exc:
                return VideoOutcome(item.path, "skipped", error=str(exc))
        if events is None:  # re-detected by another run meanwhile: claim it the usual way
            return None
        return VideoOutcome(item.path, "re-analysed", crossings=len(events.crossings))

    def _finish(self, claimed: _Claimed, result: TaskOutcome) -> VideoOutcome:
        record = claimed.task.record
        if result.disk_full:
            raise DatabaseError(result.error)  # the run stops: every other video would fail the same way
        if result.error:
            if result.trace:
                self.log(f"{record.path}: internal error, this video fails alone:\n{result.trace}")
            return self._fail_claimed(record, result.error)
        shard = read_shard(self.staging, claimed.task.key)
        if shard is None:
            return self._fail_claimed(record, f"{record.path}: its result shard vanished from staging")
        return self._ingest(claimed, shard)

    def _ingest(self, claimed: _Claimed, shard: Shard, resumed: bool = False) -> VideoOutcome:
        """Store a shard's rows in one transaction, then drop the shard."""
        record = claimed.task.record.with_stream(
            **shard.manifest["info"], frames_decoded=shard.manifest["frames_decoded"]
        )
        zones = claimed.task.zones
        try:
            with self.interrupts.shielded():
                camera = (record.camera_id, record.width, record.height, zones_hash(zones) if zones else None)
                if zones is not None and camera not in self._cameras_stored:
                    store_camera(self.db, record.camera_id, record.width, record.height, zones)
                    self._cameras_stored.add(camera)
                stored = time.perf_counter()
                self.db.run(results.write_video_tables, record, shard.tables, self.run_id)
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
            self.db.run(manifest.mark_failed, record.video_id, error, self.run_id)
        return VideoOutcome(Path(record.path), "failed", error=error)

    def _fail_unclaimed(self, item: PlannedVideo, sha256: str, error: str) -> VideoOutcome:
        """Record a failure found before the video was claimed; a done result stays (the rerun may be wrong)."""
        with self.interrupts.shielded():
            known = self.db.run(manifest.lookup_video, sha256)
            if known is None or known["status"] != "done":
                record = video_record(item, sha256, "", "", self.config.inputs.default_camera)
                self.db.run(manifest.mark_failed_new, record, error, self.run_id)
        return VideoOutcome(item.path, "failed", error=error)

    def _release_all(self, in_flight: dict[int, _Claimed], error: str) -> None:
        for claimed in in_flight.values():
            self._release(claimed.task.record, claimed.previous, error)

    def _release(self, record: VideoRecord, previous: dict | None, error: str) -> None:
        try:
            with self.interrupts.shielded():
                self.db.run(manifest.release_video, record, previous, error, self.run_id)
        except DatabaseError:
            pass  # the run ends on the database's own error, the one line worth printing; the next run cleans up
        except Exception as exc:  # noqa: BLE001 - the next run's cleanup_stale finishes the job
            self.log(f"{record.path}: could not release the claim ({exc}); the next run will clean it up")


def _timed(outcome: VideoOutcome, started: float) -> VideoOutcome:
    outcome.wall_s = time.perf_counter() - started
    return outcome
