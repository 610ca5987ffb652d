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
- SIGINT/SIGTERM (and SIGHUP, unless ignored) stop after the current video, a second one aborts it, giving back
  its claim (a reprocessed video keeps its previous result); the run is recorded ``interrupted`` and exits 128 +
  signal;
- SIGKILL or a crash leaves at most a claim, which the next run turns into a failed row (no rows) and redoes.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any, TypeGuard

from sqlalchemy.engine import Connection

from app import __version__
from app.analytics.zones import CameraZones
from app.camera_file import zones_hash
from app.common.files import FileHashes
from app.common.processes import owner_alive, process_token
from app.common.progress import log_line, stderr_is_terminal
from app.common.progress import progress as progress_bar
from app.config import JobConfig, check_paths
from app.detect.weights_check import check_weights_file
from app.errors import ClusterError, ConfigError, DatabaseError, InputFormatError, WeightsError
from app.job.cameras import store_camera
from app.job.executors import Executor, make_executor
from app.job.interrupts import Interrupts, RunAborted
from app.job.lifecycle import VideoOutcome
from app.job.plan import Planned, discover_videos, distinct_files, identified, path_key, plan_videos, planned_video
from app.job.reanalysis import PointsPrunedError, kept_events_message, reanalyse_video, video_frame_size
from app.job.shards import (
    Shard,
    ShardTable,
    check_staging,
    delete_shard,
    read_shard,
    remove_stale_temporaries,
    shard_exists,
    shard_location,
)
from app.job.video_pipeline import (
    DetectorSource,
    detection_region,
    detector_sha256,
    detector_weights,
    load_embedder,
    load_type_classifier,
)
from app.job.worker import WorkerSettings, prime_worker_cache
from app.report.flows import overlapping_videos
from app.store import labels as label_store
from app.store import manifest, migrate, queries, report_queries, results
from app.store.database import Database
from app.values import RunStatus, Video, VideoStatus

DONE = (VideoStatus.DONE, VideoStatus.REANALYSED)
"""Outcomes that leave a video's rows current."""
KNOWN_FOR_S = 5.0
"""How old the stored state a video is skipped on may be (read ahead for many videos in one transaction)."""
LOOK_AHEAD = 500
"""How many videos' stored states one read fetches."""
ASPECT_TOLERANCE = 0.02
"""How far a video's width / height may be from its camera file's frame before the job says the zones stretch."""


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
        return self.count(VideoStatus.FAILED)

    @property
    def status(self) -> RunStatus:
        """The run's status in the ``runs`` table: ok, failed (some video failed) or interrupted."""
        if self.interrupted_by:
            return RunStatus.INTERRUPTED
        return RunStatus.FAILED if self.failed else RunStatus.OK

    @property
    def exit_code(self) -> int:
        """0 ok, 1 some video failed, 128 + signal (130 SIGINT, 143 SIGTERM, 129 SIGHUP) when stopped early."""
        if self.interrupted_by:
            return 128 + int(self.interrupted_by)
        return 1 if self.failed else 0


def process_videos(
    config: JobConfig,
    paths: list[Path],
    argv: list[str],
    progress: bool = True,
    log: Callable[[str], None] = log_line,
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
    check_paths(config, given_videos=bool(paths))
    check_staging(scale.staging, config.source)
    if config.detector.detections_dir is not None and config.detector.weights is not None:
        log(
            f"note: detector.weights ({config.detector.weights}) is set, but the det files of "
            f"{config.detector.detections_dir} stand in for the detector: the weights are not used"
        )
    if config.detector.detections_dir is not None and config.detector.van_from is not None:
        log(
            f"note: detector.van_from ({config.detector.van_from}) has no effect with det files, whose classes are "
            "read as written: make them with it (`traffic-job detect --job` with [detector] van_from)"
        )
    if config.detector.detections_dir is not None and config.detector.own_size:
        log(
            "note: detector.own_size has no effect with det files, whose boxes are read as written: make them with "
            "it (`traffic-job detect --own-size`)"
        )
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
    found, zones_of = plan_videos(config, videos)
    planned, same_files = distinct_files(found)
    for item, kept in same_files:
        log(f"{planned_video(item).path}: the same file as {kept}, processed once under that name")
    _note_videos_without_camera(config, planned, zones_of, log)
    _check_one_det_file(config, planned)
    if config.detector.detections_dir is None:
        try:
            check_weights_file(detector_weights(config))
        except WeightsError as exc:
            raise WeightsError(f"{config.source}: detector.weights: {exc}") from exc
    if config.classifier.type_classifier is not None:
        try:
            check_weights_file(config.classifier.type_classifier)
        except WeightsError as exc:
            raise WeightsError(f"{config.source}: classifier.type_classifier: {exc}") from exc
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s)
    hashes = FileHashes()
    letterbox = _load_models(config, log) if _needs_models(config, planned, zones_of, hashes, db) else None
    staging = scale.staging or f"{Path(config.database).resolve()}.staging"
    uses_gpu = config.detector.detections_dir is None and str(config.detector.device).startswith("cuda")
    executor = make_executor(scale, uses_gpu)
    finished = False
    try:
        with Interrupts(log) as interrupts:
            with interrupts.shielded(), db.kept_open():  # the run's first transactions open the file once
                db.ensure_schema()
                _clean_up_dead_runs(db, log)
                remove_stale_temporaries(staging, owner_alive)
                run_id = db.run(manifest.begin_run, argv, config.to_json(), __version__, _this_process())
            job = _BatchRun(config, zones_of, db, run_id, staging, interrupts, progress, log, hashes, letterbox)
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
                interrupts.received()  # every video handled: nothing is left to abort
            except (RunAborted, KeyboardInterrupt) as exc:
                interrupts.received()
                interrupts.signum = interrupts.signum or getattr(exc, "signum", signal.SIGINT)
            except BaseException:
                interrupts.received()
                _finish_quietly(db, run_id, outcomes, job.released_failed, interrupts)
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
                    report.failed + job.released_failed,  # an aborted video is failed too
                    report.count(VideoStatus.SKIPPED, VideoStatus.BUSY),
                )
            finished = not stopped_early
            _note_overlaps(db, outcomes, log)
            _note_other_analyses(db, outcomes, log)
            _note_guessed_starts(outcomes, log)
    finally:
        # Every video handled: let the workers exit on their own, so they release their semaphores and
        # print nothing; otherwise stop them now.
        executor.close(cancel=not finished)
    _remove_if_empty(staging)
    return report


def _needs_models(
    config: JobConfig,
    planned: list[Planned],
    zones_of: dict[str, CameraZones | None],
    hashes: FileHashes,
    db: Database,
) -> bool:
    """Whether some planned video may have to be detected and tracked: one the database does not hold done with
    the same model and tracking settings (every one, with ``force``). Only reads: a rerun whose videos are all
    done, or only re-analysed, never loads a model (nor imports torch). The claims decide again, per video."""
    candidates: list[tuple[str, str, str]] = []
    for item in planned:
        if isinstance(item, VideoOutcome):
            continue  # it fails before it is claimed
        try:
            sha256 = hashes.sha256(item.path)
            model_sha256 = detector_sha256(config, item.path, hashes.sha256)
        except (OSError, InputFormatError):
            continue  # fails alone when claimed
        region = detection_region(config, zones_of[item.camera_id])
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
        known_by_hash = manifest.lookup_videos(connection, [sha256 for sha256, _, _ in candidates])
        for sha256, model_sha256, config_hash in candidates:
            known = known_by_hash.get(sha256)
            if known is None or known["status"] != VideoStatus.DONE:
                return True
            if (known["model_sha256"], known["config_hash"]) != (model_sha256, config_hash):
                return True
    return False


def _load_models(config: JobConfig, log: Callable[[str], None]) -> int | None:
    """Load the detector, embedder and type classifier once, before the database is written, so bad weights are a
    configuration error (exit 2); the inline executor's tasks then use these very models (prime_worker_cache),
    other workers load their own. Returns the detector's letterbox size (None with det files)."""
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
    return source.img_size


def outcome_line(outcome: VideoOutcome) -> str:
    """How one video ended, as the one line a log without a terminal gets for it: its path, status, then frames,
    tracks and seconds (done), crossings (re-analysed) or the error (failed, busy)."""
    seconds = f"{outcome.wall_s:.1f} s" if outcome.wall_s >= 10 else f"{outcome.wall_s:.2f} s"
    path = outcome.video.path
    if outcome.status == VideoStatus.DONE:
        resumed = ", from the shard an earlier or concurrent run left" if outcome.resumed else ""
        frames = outcome.video.frames_decoded or 0
        note = f"; {outcome.note}" if outcome.note else ""
        return f"{path}: done, {frames} frames, {outcome.tracks} tracks, {seconds}{resumed}{note}"
    if outcome.status == VideoStatus.REANALYSED:
        return f"{path}: re-analysed (events from stored tracks), {outcome.crossings} crossings, {seconds}"
    if outcome.status == VideoStatus.SKIPPED:
        reason = (
            outcome.error.removeprefix(f"{path}: ") if outcome.error else "done before with the same model and config"
        )
        return f"{path}: skipped ({reason}), {seconds}"
    reason = outcome.error.removeprefix(f"{path}: ")  # errors name their file already
    return f"{path}: {outcome.status} after {seconds}: {reason}"


def _note_overlaps(db: Database, outcomes: list[VideoOutcome], log: Callable[[str], None]) -> None:
    """Say which videos stored this run share recording time with another stored video of their camera: the
    flows count the vehicles of that time twice (two recorders under one camera id, a re-export beside its
    original, a start time read wrongly from a name). Said by each run that stores or re-analyses one of them."""
    stored = {o.video.video_id: o.video for o in outcomes if o.status in DONE}
    for camera in sorted({video.camera_id for video in stored.values()}):
        try:
            videos = db.run(report_queries.camera_videos, camera)
        except DatabaseError as exc:  # the run is recorded already: a note lost, not the run
            log(f"note: could not check camera {camera}'s videos for overlapping recordings: {exc}")
            continue
        for a, b, (lo, hi) in overlapping_videos(videos):
            if a["video_id"] in stored or b["video_id"] in stored:
                log(
                    f"note: {b['path']} shares {(hi - lo).total_seconds() / 60:.1f} min of recording with "
                    f"{a['path']} (camera {camera}, from {lo:%Y-%m-%d %H:%M:%S} UTC): both are counted, so the flows "
                    "count that time's vehicles twice; check the start times, or keep one of the two"
                )


def _note_guessed_starts(outcomes: list[VideoOutcome], log: Callable[[str], None]) -> None:
    """Say which videos this run stored with the start time read from the file's modification time, the fallback
    when neither the name nor a sidecar gives one: a recorder writes a file to its end, so that time is often
    when the recording ended, and every count would land that much later."""
    guessed = [str(o.video.path) for o in outcomes if o.status == VideoStatus.DONE and o.video.start_source == "mtime"]
    if guessed:
        log(
            f"note: {len(guessed)} video(s) stored with the start time of their file's modification time "
            f"({', '.join(guessed[:3])}{', ...' if len(guessed) > 3 else ''}), no start time being in the name or a "
            "sidecar: that is often when the recording ended, not when it began; name the files "
            "CAMERA_YYYYMMDDTHHMMSS or give a sidecar (docs/configuration.md) and process them again"
        )


def _note_other_analyses(db: Database, outcomes: list[VideoOutcome], log: Callable[[str], None]) -> None:
    """Say when a camera's videos handled this run now have their events from its camera file (and analytics
    settings) as they are, while other stored videos of it, not among this run's, keep theirs from an earlier
    one: a line renamed in one video's flows would read 0 in the others'. ``analyze`` recomputes them."""
    current = {(o.video.camera_id, o.video.analytics_hash) for o in outcomes if o.status in DONE}
    for camera, analytics_hash in sorted(current):
        try:
            others = db.run(queries.videos_analysed_otherwise, camera, analytics_hash)
        except DatabaseError:
            continue  # the run is recorded: a note lost, not the run (the overlap note says why already)
        if others:
            log(
                f"note: camera {camera}: {len(others)} other stored video(s) ({', '.join(others[:3])}"
                f"{', ...' if len(others) > 3 else ''}) have their events from an earlier camera file or analytics "
                f"settings; `traffic-job analyze --camera {camera}` recomputes them from their stored tracks"
            )


def _states_and_failures(connection: Connection, sha256s: list[str]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The stored states of these contents and the paths with a failed row, in the one transaction."""
    return manifest.lookup_videos(connection, sha256s), queries.failed_paths(connection)


def _write_result(
    connection: Connection,
    video: Video,
    tables: dict[str, ShardTable],
    run_id: int,
    trained: frozenset[tuple[int, int]] | None,
) -> None:
    """A video's result in one transaction: its rows, and with a type classifier (``trained``: its training
    tracks) those of its tracks it learnt from."""
    results.write_video_tables(connection, video, tables, run_id)
    if trained is not None:
        label_store.set_training_tracks(connection, video.video_id, trained)


def _this_process() -> tuple[int, str, str | None]:
    """(pid, host, process token) of this run: what its claims and its runs row record as their owner."""
    return os.getpid(), socket.gethostname(), process_token(os.getpid())


def _note_videos_without_camera(
    config: JobConfig, planned: list[Planned], zones_of: dict[str, CameraZones | None], log: Callable[[str], None]
) -> None:
    """Say once which videos nothing will be counted in, because their camera has no camera file.

    Those that name no camera (from their name or a sidecar) go to ``input.default_camera``; those of a named
    camera are pointed out where a zones folder is given but holds no ``<camera>.yaml`` for it, which is what a
    camera file saved under another name looks like. Without a zones folder the job stores trajectories only, as
    asked.
    """
    default = config.inputs.default_camera
    videos = [item for item in planned if isinstance(item, Video) and zones_of[item.camera_id] is None]
    lost = [item.path.name for item in videos if item.camera_id == default]
    if lost:
        shown = ", ".join(lost[:5]) + (f" and {len(lost) - 5} more" if len(lost) > 5 else "")
        log(
            f"note: {len(lost)} video(s) name no camera ({shown}): they are stored under camera "
            f"{default!r}, which has no camera file, so this run counts nothing in them. Name them like "
            f'c010_20261212T060000.mp4 (input.camera_pattern), or put a sidecar <video>.json with {{"camera": "c010"}} '
            "beside each"
        )
    if config.zones_dir is None:
        return
    named = sorted({item.camera_id for item in videos if item.camera_id != default})
    if named:
        files = ", ".join(str(config.zones_dir / f"{camera}.yaml") for camera in named[:5])
        more = f" and {len(named) - 5} more" if len(named) > 5 else ""
        log(
            f"note: {len(named)} camera(s) of these videos have no camera file ({files}{more}), so this run "
            f"counts nothing in their videos (counts stored before are kept): the job finds a camera's file by "
            f"its name (`traffic-job zones validate {config.zones_dir}` warns of a file named for another camera)"
        )


def _check_one_det_file(config: JobConfig, planned: list[Planned]) -> None:
    """A det file given in place of the folder of det files is one video's: ConfigError when there are more, so
    that no video is tracked on another's detections."""
    given = config.detector.detections_dir
    videos = [item for item in planned if isinstance(item, Video)]
    if given is not None and given.is_file() and len(videos) > 1:
        raise ConfigError(
            f"{config.source}: detector.detections_dir: {given} is one det file, but there are {len(videos)} videos "
            "to process; give the folder of det files, each named after its video (<video stem>.txt)"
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


def _finish_quietly(
    db: Database, run_id: int, outcomes: list[VideoOutcome], released_failed: int, interrupts: Interrupts
) -> None:
    """Record a run that ends on an error as failed, if the database still lets us (the error is raised anyway);
    ``released_failed``: the videos it had in flight that its end left failed (they have no outcome)."""
    report = RunReport(run_id, outcomes)
    try:
        with interrupts.shielded():
            db.run(
                manifest.finish_run,
                run_id,
                RunStatus.FAILED,
                report.count(*DONE),
                report.failed + released_failed,
                report.count(VideoStatus.SKIPPED, VideoStatus.BUSY),
            )
    except Exception:  # noqa: BLE001 - the original error is the one to report
        pass


_InFlight = tuple[Video, dict[str, Any] | None, float]
"""A video this run claimed, its row before the claim (a done result comes back if the run is interrupted), and
when its handling started."""


class _BatchRun:
    """One run's per-video work: hash and claim, hand to the executor, ingest the shard it writes; every way a
    video can fail ends in its row."""

    def __init__(
        self,
        config: JobConfig,
        zones_of: dict[str, CameraZones | None],
        db: Database,
        run_id: int,
        staging: str,
        interrupts: Interrupts,
        progress: bool,
        log: Callable[[str], None],
        hashes: FileHashes | None = None,
        letterbox: int | None = None,
    ) -> None:
        self.config = config
        self.zones_of = zones_of
        """The camera file of every camera the plan found (None: it has none)."""
        self.hashes = hashes or FileHashes()
        self.db = db
        self.run_id = run_id
        self.settings = WorkerSettings(config, staging, progress)
        self.staging = staging
        self.interrupts = interrupts
        self.lines = progress and not stderr_is_terminal()
        """Progress as whole lines (stderr is no terminal): a line as each video starts and as it ends."""
        self.log = log
        self._cameras_stored: set[tuple] = set()
        self.letterbox = letterbox
        """The detector's letterbox size, when this run loaded it (None: det files, or nothing to detect)."""
        self._enlarged_cameras: set[str] = set()
        """Cameras this run named as enlarged by the letterbox (said once a camera, whatever its frame sizes)."""
        self._known: dict[str, dict | None] = {}
        """The stored state of the next videos, by content hash, read in one transaction at ``_known_at``."""
        self._known_at = -math.inf
        self._failed_paths: set[str] = set()
        """Paths with a failed row, read with the stored states: a done content found back at one forgets that
        failure."""
        self._trained: frozenset[tuple[int, int]] | None = None
        """The type classifier's training tracks (read at the first video stored with it)."""
        self.released_failed = 0
        """Videos in flight that the run's end left failed (new ones; a done one gets its result back)."""

    def run(self, planned: list[Planned], executor: Executor, handled: Callable[[VideoOutcome], None]) -> None:
        """Claim videos while the executor has room, ingest each shard as it lands, until all are handled.

        A stop request lets the videos in flight finish; an abort (or any error) gives back their claims.
        """
        pending = deque(planned)
        in_flight: dict[int, _InFlight] = {}
        try:
            while True:
                while pending and len(in_flight) < executor.capacity and not self.interrupts.stop_requested:
                    started = time.perf_counter()
                    with self.db.kept_open():  # the claim's few transactions open the file once
                        claimed = self._claim(pending.popleft(), pending)
                    if isinstance(claimed, VideoOutcome):
                        handled(_timed(claimed, started))
                        continue
                    video = claimed[0]
                    found = read_shard(self.staging, video)
                    if found is not None:  # finished by a run that died before ingesting it
                        in_flight[video.video_id] = claimed
                        with self.db.kept_open():
                            outcome = self._ingest(claimed, *found, resumed=True)
                        del in_flight[video.video_id]
                        handled(_timed(outcome, started))
                        continue
                    in_flight[video.video_id] = claimed
                    self.interrupts.check()
                    if self.lines:
                        self.log(f"{video.path}: started (detect and track)")
                    executor.submit(video, self.zones_of[video.camera_id], self.settings)
                if not in_flight:
                    return
                for result in executor.wait_any():
                    self.interrupts.check()  # an abort that did not reach the main thread's code: store nothing
                    claimed = in_flight[result.video.video_id]
                    with self.db.kept_open():
                        outcome = self._finish(claimed, result)
                    del in_flight[result.video.video_id]
                    handled(_timed(outcome, claimed[2]))
        except DatabaseError as exc:  # the database, or the staging disk (full: no video would fare better)
            self._release_all(in_flight, f"interrupted: run {self.run_id} stopped on: {exc}")
            raise
        except ClusterError as exc:
            self._release_all(in_flight, f"interrupted: run {self.run_id} stopped on: {exc}")
            raise
        except BaseException as exc:  # the second SIGINT/SIGTERM, Ctrl-C, or a bug of the driver
            if isinstance(exc, RunAborted):
                self.interrupts.received()
            signum = signal.SIGINT if isinstance(exc, KeyboardInterrupt) else getattr(exc, "signum", None)
            stopped = signal.Signals(signum).name if signum else f"{type(exc).__name__} ({exc})"
            self._release_all(
                in_flight, f"interrupted: {stopped} stopped run {self.run_id} before this video was stored"
            )
            raise

    def _claim(self, item: Planned, upcoming: Iterable[Planned] = ()) -> _InFlight | VideoOutcome:
        planned = planned_video(item)
        path = planned.path
        started = time.perf_counter()
        try:
            sha256 = self.hashes.sha256(path)
        except FileNotFoundError:
            return VideoOutcome(planned, VideoStatus.FAILED, error=f"{path}: vanished before it could be read")
        except OSError as exc:
            # No content hash to key it by: keyed by its path instead, until it can be read.
            return self._fail_unclaimed(planned, path_key(path), f"{path}: cannot read: {exc.strerror or exc}")
        if isinstance(item, VideoOutcome):
            return self._fail_unclaimed(planned, sha256, item.error)
        try:
            model_sha256 = detector_sha256(self.config, path, self.hashes.sha256)
        except InputFormatError as exc:
            return self._fail_unclaimed(planned, sha256, str(exc))
        zones = self.zones_of[planned.camera_id]
        region = detection_region(self.config, zones)
        config_hash = self.config.tracking_hash(region.as_tuple() if region is not None else None)
        analytics_hash = self.config.analytics.rows_hash(zones_hash(zones) if zones else "")
        video = identified(planned, sha256, config_hash, model_sha256, analytics_hash)
        known = self._stored_state(sha256, upcoming)
        copy_of = self._stored_copy(known, video)
        if copy_of is not None:
            return VideoOutcome(video, VideoStatus.SKIPPED, error=copy_of)
        moved = _origin_changed(known, video)
        if not moved and known is not None and known["status"] == VideoStatus.DONE and known["path"] != str(path):
            with self.interrupts.shielded():  # renamed or moved, its old path gone (a copy was skipped above)
                self.db.run(manifest.set_video_path, video.video_id, str(path))
            self.log(f"{path}: the stored video of {known['path']}, renamed or moved: its row names this path now")
            known["path"] = str(path)
        if not self.config.force and not moved:
            if _done_alike(known, video) and known["analytics_hash"] == video.analytics_hash:
                if str(video.path) in self._failed_paths:  # else no write: a night of unchanged files only reads
                    with self.interrupts.shielded():
                        self.db.run(manifest.forget_failures_at, video)
                return VideoOutcome(video, VideoStatus.SKIPPED)
            reanalysed = self._reanalyse(video) if _done_alike(known, video) else None
            if reanalysed is not None:
                return reanalysed
        if moved:
            assert known is not None
            self.log(
                f"{path}: stored for camera {known['camera_id']!r} from {known['recorded_at']:%Y-%m-%d %H:%M:%S}, now "
                f"camera {video.camera_id!r} from {video.recorded_at:%Y-%m-%d %H:%M:%S} (its name or sidecar "
                "changed): detected again, so that its rows carry the new camera and times"
            )
        with self.interrupts.shielded():
            decision, previous = self.db.run(
                manifest.claim_video, video, self.run_id, self.config.force or moved, owner_alive
            )
        if decision == VideoStatus.BUSY:
            held = previous or {}
            return VideoOutcome(
                video,
                VideoStatus.BUSY,
                error=f"being processed by pid {held.get('owner_pid')} on {held.get('owner_host')} "
                f"(run {held.get('run_id')})",
            )
        if decision == VideoStatus.SKIPPED:  # stored meanwhile, by this run (a copy earlier in it) or another
            return VideoOutcome(video, decision, error=self._stored_copy(previous, video) or "")
        if decision != VideoStatus.PROCESSING:
            return VideoOutcome(video, decision)
        if not (self.config.force or moved) and previous is not None and previous["status"] == VideoStatus.DONE:
            self.log(f"{path}: detected again: {self._why_detected_again(previous, video)}")
        return video, previous, started

    def _why_detected_again(self, known: dict, video: Video) -> str:
        """Why a done video's stored tracks do not do (a long night's first question): new weights, or the
        tracking settings that differ from those of the run that stored it."""
        if known["model_sha256"] != video.model_sha256:
            return "its det file changed" if self.config.detector.detections_dir else "the detector's weights changed"
        with self.interrupts.shielded():
            stored = self.db.run(manifest.run_config, known["run_id"])
        changes = self.config.tracking_changes(stored)
        if not changes:
            return "its tracking settings changed (the part of the frame detected, or settings not recorded)"
        shown = ", ".join(changes[:4]) + (f" and {len(changes) - 4} more" if len(changes) > 4 else "")
        return f"tracking settings differ from those it was stored with ({shown})"

    def _stored_state(self, sha256: str, upcoming: Iterable[Planned]) -> dict | None:
        """The stored state of the video with this hash, at most :data:`KNOWN_FOR_S` old: read afresh, with that
        of the next :data:`LOOK_AHEAD` videos, in one transaction. A night of a thousand unchanged files then
        skips them in a few transactions, not two each (a DuckDB connection costs about 17 ms to open)."""
        if sha256 not in self._known or time.monotonic() - self._known_at > KNOWN_FOR_S:
            wanted = [sha256]
            for item in islice(upcoming, LOOK_AHEAD - 1):
                try:
                    wanted.append(self.hashes.sha256(planned_video(item).path))  # hashed by _needs_models already
                except OSError:
                    continue  # fails alone when claimed
            with self.interrupts.shielded():
                found, failed = self.db.run(_states_and_failures, wanted)
            self._known = {digest: found.get(digest) for digest in wanted}
            self._failed_paths = set(failed)
            self._known_at = time.monotonic()
        return self._known[sha256]

    def _stored_copy(self, known: dict | None, video: Video) -> str | None:
        """Why ``video`` is not stored: another file with the same content, still there, is stored already (one
        content is one ``videos`` row, so storing it again would move that file's counts to this one's camera and
        times, and back the next night). None when it is no copy: new, the stored file itself, or moved here."""
        if known is None or known["status"] != VideoStatus.DONE or known["path"] == str(video.path):
            return None
        other = Path(known["path"])
        try:
            if not other.is_file() or self.hashes.sha256(other) != video.sha256:
                return None
        except OSError:
            return None
        return (
            f"{video.path}: the same content as {other}, stored for camera {known['camera_id']!r} from "
            f"{known['recorded_at']:%Y-%m-%d %H:%M:%S}: a content is stored once (remove or rename one of the two)"
        )

    def _reanalyse(self, video: Video) -> VideoOutcome | None:
        """Recompute the events of a video whose stored tracks are current (same model and tracking hash) but
        whose camera file or analytics settings changed, from those tracks, in one transaction; never detects.

        None when the video needs more (or nothing): not done, other tracks, or the same analytics hash.
        """
        with self.interrupts.shielded():
            known = self.db.run(manifest.lookup_video, video.sha256)
            if not (
                known is not None
                and known["status"] == VideoStatus.DONE
                and (known["model_sha256"], known["config_hash"]) == (video.model_sha256, video.config_hash)
                and known["analytics_hash"] != video.analytics_hash
            ):
                return None
            zones = self.zones_of[video.camera_id]
            if zones is None and self.db.run(results.has_events, video.video_id):
                kept = kept_events_message(video.path, video.camera_id, self.config.zones_dir)
                return VideoOutcome(video, VideoStatus.SKIPPED, error=kept)
            if zones is not None and (video.camera_id, zones_hash(zones)) not in self._cameras_stored:
                stored = self.db.run(queries.stored_video, video.video_id) or {}
                self._store_camera((video.camera_id, zones_hash(zones)), video, video_frame_size(stored, zones), zones)
            try:
                events = reanalyse_video(
                    self.db, video.video_id, zones, self.config.analytics, (video.model_sha256, video.config_hash)
                )
            except PointsPrunedError as exc:
                return VideoOutcome(video, VideoStatus.SKIPPED, error=str(exc))
        if events is None:  # re-detected by another run meanwhile: claim it the usual way
            return None
        return VideoOutcome(video, VideoStatus.REANALYSED, crossings=events.crossings)

    def _finish(self, claimed: _InFlight, result: VideoOutcome) -> VideoOutcome:
        video = claimed[0]
        if result.disk_full:
            raise DatabaseError(result.error)  # the run stops: every other video would fail the same way
        if result.status != VideoStatus.DONE:
            if result.trace:
                self.log(f"{video.path}: internal error, this video fails alone:\n{result.trace}")
            return self._fail_claimed(video, result.error)
        found = read_shard(self.staging, video)
        if found is None:
            return self._fail_claimed(video, f"{video.path}: its result shard vanished from staging")
        return self._ingest(claimed, *found, note=result.note)

    def _store_camera(self, key: tuple, video: Video, size: tuple[int | None, int | None], zones: CameraZones) -> None:
        """Store the camera's row and zones for its videos of ``size`` (width, height), remembered under ``key``
        so that this run stores them once; and say when the camera file was drawn on a frame of another shape:
        its zones are stretched to fit (a camera file of a 640x360 stream used for the 320x240 one), so its lines
        are not where they were drawn; and, once a camera, when the detector enlarges its frames to the letterbox
        while ``detector.own_size`` is off."""
        store_camera(self.db, video.camera_id, *size, zones)
        self._cameras_stored.add(key)
        (video_w, video_h), (width, height) = size, zones.frame_size
        if video_w and video_h and abs(video_w * height / (video_h * width) - 1) > ASPECT_TOLERANCE:
            self.log(
                f"note: {video.path} is {video_w}x{video_h}, but camera {video.camera_id}'s camera file was "
                f"drawn on a {width}x{height} frame, another shape: its lines and polygons are stretched to fit (check "
                "them with traffic-job zones preview on this video)"
            )
        if self.config.detector.own_size or video.camera_id in self._enlarged_cameras:
            return
        if self.letterbox is not None and video_w and video_h:
            from app.detect.detector import own_size

            if own_size((video_h, video_w)) < self.letterbox:
                self._enlarged_cameras.add(video.camera_id)
                self.log(
                    f"note: camera {video.camera_id}'s {video_w}x{video_h} videos are enlarged to the detector's "
                    f"{self.letterbox} px letterbox: [detector] own_size = true (--own-size) also detects each frame "
                    "at its own size, which on a 320x240 camera counted vehicles the enlarged frame scored too low "
                    "(docs/count-errors.md; it is job-wide, and re-detects every stored video once)"
                )

    def _ingest(
        self, claimed: _InFlight, shard: Shard, tables: dict[str, ShardTable], resumed: bool = False, note: str = ""
    ) -> VideoOutcome:
        """Store a shard's rows in one transaction, then drop the shard; ``note``: the worker's on the video."""
        video = claimed[0].with_stream(shard.video)
        zones = self.zones_of[video.camera_id]
        location = shard_location(self.staging, video)
        trained = self._trained_tracks()
        self.interrupts.check()  # an abort a finaliser dropped while the shard was read: store nothing
        try:
            with self.interrupts.shielded():
                camera = (video.camera_id, video.width, video.height, zones_hash(zones) if zones else None)
                if zones is not None and camera not in self._cameras_stored:
                    self._store_camera(camera, video, (video.width, video.height), zones)
                stored = time.perf_counter()
                self.db.run(_write_result, video, tables, self.run_id, trained)
                seconds = {**shard.seconds, "database": time.perf_counter() - stored}
        except ValueError as exc:  # a shard that does not fit the schema: recompute it next time
            delete_shard(location, self.staging)
            return self._fail_claimed(video, f"internal error: unusable result shard: {exc}")
        except OSError:
            if shard_exists(self.staging, video):
                raise
            # landed and dropped by another run of the same content meanwhile (--force)
            return self._fail_claimed(
                video, f"{video.path}: its result shard vanished from staging while it was stored"
            )
        delete_shard(location, self.staging)
        tracks = tables["tracks"].num_rows if "tracks" in tables else 0
        return VideoOutcome(video, VideoStatus.DONE, tracks=tracks, resumed=resumed, seconds=seconds, note=note)

    def _trained_tracks(self) -> frozenset[tuple[int, int]] | None:
        """The job's type classifier's training tracks (:attr:`TypeClassifierCheckpoint.trained_tracks`, read at
        the first video stored with it), recorded with the tracks as ``classify apply`` records them; None without
        a classifier."""
        path = self.config.classifier.type_classifier
        if path is None:
            return None
        if self._trained is None:
            from app.classify.checkpoint import read_type_checkpoint

            self._trained = read_type_checkpoint(path).trained_tracks
        return self._trained

    def _fail_claimed(self, video: Video, error: str) -> VideoOutcome:
        """Fail a video this run claimed; if another run took the claim over or stored the video meanwhile, its
        state stands and the video is skipped here, saying so."""
        with self.interrupts.shielded():
            other = self.db.run(manifest.fail_claim, video.video_id, error, self.run_id)
        if other is None:
            return VideoOutcome(video, VideoStatus.FAILED, error=error)
        state = {VideoStatus.DONE: "stored", VideoStatus.PROCESSING: "taken over", VideoStatus.FAILED: "failed"}
        happened = f"{state.get(other['status'], other['status'])} by run {other['run_id']}" if other else "removed"
        return VideoOutcome(
            video,
            VideoStatus.SKIPPED,
            error=f"{video.path}: {happened} meanwhile (a --force run takes over the videos of a run going at the "
            f"same time); this run left it as it is: {error}",
        )

    def _fail_unclaimed(self, planned: Video, sha256: str, error: str) -> VideoOutcome:
        """Record a failure found before the video was claimed; a done result stays (the rerun may be wrong)."""
        video = identified(planned, sha256, default_camera=self.config.inputs.default_camera)
        with self.interrupts.shielded():
            known = self.db.run(manifest.lookup_video, sha256)
            if known is None or known["status"] != VideoStatus.DONE:
                self.db.run(manifest.mark_failed_new, video, error, self.run_id)
        return VideoOutcome(video, VideoStatus.FAILED, error=error)

    def _release_all(self, in_flight: dict[int, _InFlight], error: str) -> None:
        for video, previous, _ in in_flight.values():
            self._release(video, previous, error)

    def _release(self, video: Video, previous: dict[str, Any] | None, error: str) -> None:
        try:
            with self.interrupts.shielded():
                changed = self.db.run(manifest.release_video, video, previous, error, self.run_id)
            if changed and (previous is None or previous["status"] != VideoStatus.DONE):
                self.released_failed += 1
        except DatabaseError:
            pass  # the run ends on the database's own error, the one line worth printing; the next run cleans up
        except Exception as exc:  # noqa: BLE001 - the next run's cleanup_stale finishes the job
            self.log(f"{video.path}: could not release the claim ({exc}); the next run will clean it up")


def _origin_changed(known: dict | None, video: Video) -> bool:
    """Whether a stored video now names another camera or start time (its name or sidecar was corrected): its
    rows must be made again, since they carry both. A start time from the file's mtime, the fallback, changes
    nothing: copying a file moves its mtime, not its recording."""
    if known is None or known["status"] != VideoStatus.DONE:
        return False
    return known["camera_id"] != video.camera_id or (
        known["recorded_at"] != video.recorded_at and video.start_source != "mtime"
    )


def _done_alike(known: dict | None, video: Video) -> TypeGuard[dict]:
    """Whether the stored state says ``video`` is done with its model and tracking settings."""
    return (
        known is not None
        and known["status"] == VideoStatus.DONE
        and (known["model_sha256"], known["config_hash"]) == (video.model_sha256, video.config_hash)
    )


def _timed(outcome: VideoOutcome, started: float) -> VideoOutcome:
    outcome.wall_s = time.perf_counter() - started
    return outcome
