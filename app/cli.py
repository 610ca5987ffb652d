"""The ``traffic-job`` command line: thin wrappers that build the config, call a stage and print the result.

Exit codes: 0 ok, 1 some videos failed, 2 usage or configuration error. A user mistake is one line on stderr,
never a traceback.
"""

from __future__ import annotations

import gc
import signal
import sys
from datetime import UTC
from pathlib import Path
from typing import Any

import click

from app import __version__
from app.cli_audit import audit, labels, report_accuracy
from app.cli_classify import classify, ui
from app.cli_common import SAMPLE_RATE, TRACKER_PRESETS, job_config, setting
from app.cli_common import check_output_file as _check_output_file
from app.cli_common import emit as _emit
from app.cli_common import reports_errors as _reports_errors
from app.cli_prune import db_prune
from app.cli_reid import eval_ablation, reid
from app.common.stage_clock import STAGES

_PATH = click.Path(path_type=Path)
_EXISTING = click.Path(exists=True, path_type=Path)


_OWN_SIZE = setting(
    "detector.own_size",
    "--own-size/--no-own-size",
    default=None,
    help="Also detect a frame smaller than the letterbox at its own size, one box per vehicle across the two sizes "
    "(a low-resolution camera; [detector] own_size).",
)
"""``--own-size`` of ``process`` and ``detect``."""


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="traffic-job")
def main() -> None:
    """traffic-job: archived road videos in, vehicle trajectories and traffic counts in DuckDB out.

    The nightly job is `traffic-job process`; `traffic-job COMMAND --help` explains each command.
    """


@main.command()
@click.argument("videos", nargs=-1, type=_PATH)
@click.option("--job", "job_file", type=_PATH, help="Job file (TOML); default: built-in defaults.")
@setting(
    "output.database",
    "--db",
    "database",
    type=_PATH,
    expose_value=True,
    help="DuckDB file to write (created and migrated if new).",
)
@setting("output.zones", "--zones", "zones_dir", type=_PATH, help="Folder of zones/<camera>.yaml camera files.")
@setting(
    "detector.weights",
    "--weights",
    type=_PATH,
    expose_value=True,
    help="Detector weights: ours, an official YOLOv5 .pt, or .onnx.",
)
@setting(
    "detector.detections_dir",
    "--detections",
    "detections_dir",
    type=_PATH,
    help="Folder of MOTChallenge det files, one per video named after it, used instead of a detector (or the det "
    "file of a single video).",
)
@setting("detector.van_from", "--van-from", help="A class of the model to count as van (COCO has none), e.g. truck.")
@_OWN_SIZE
@setting("tracker.reid", "--reid", help="Appearance embedder of the tracker: none, cnn, resnet36 or onnx:PATH.")
@setting("tracker.reid_weights", "--reid-weights", type=_PATH, help="Embedder checkpoint for --reid cnn|resnet36.")
@setting(
    "classifier.type_classifier",
    "--type-classifier",
    type=_PATH,
    help="Vehicle-type classifier (classify train) to re-class tracks.",
)
@setting(
    "tracker.kf",
    "--kf",
    type=click.Choice(["xywh", "xyah"]),
    help="Kalman state: width (paper) or aspect (original).",
)
@setting(
    "tracker.preset",
    "--preset",
    type=click.Choice(TRACKER_PRESETS),
    help="Tracker preset: counting (default: built for batch counting at any rate), moving (counting for a camera "
    "that moves: a dashcam, a drone) or paper (DeepSORT, paper 5.1).",
)
@setting(
    "tracker.min_conf",
    "--conf",
    type=float,
    help="Tracker: detections at or above this start and confirm tracks (0.5).",
)
@setting(
    "video.sample_fps",
    "--sample-fps",
    type=SAMPLE_RATE,
    help="Frames per second to process, or 'native' (the default without a job file).",
)
@setting(
    "input.patterns",
    "--pattern",
    multiple=True,
    help="File-name pattern of the videos, e.g. '*.ts'; repeat for each. Folders are searched for them, and a file "
    "named on the command line must match one (default *.mp4, *.avi, *.mkv, *.mov, or the job's [input] patterns).",
)
@click.option(
    "--force", is_flag=True, default=None, help="Reprocess videos already done with the same model and config."
)
@setting(
    "scale.workers",
    "--workers",
    type=click.IntRange(min=1),
    help="Videos computed at once: local worker processes (default 1: in this process), or Ray tasks in flight.",
)
@setting(
    "scale.executor",
    "--executor",
    type=click.Choice(["local", "ray"]),
    help="This machine (default) or a Ray cluster.",
)
@setting("scale.address", "--address", help="Ray cluster for --executor ray: auto, HOST:PORT or ray://HOST:10001.")
@setting("scale.staging", "--staging", help="Folder or pyarrow filesystem URI for result shards, seen by every worker.")
@click.option("--json", "as_json", is_flag=True, help="Print the run summary as JSON.")
@click.option(
    "--quiet",
    is_flag=True,
    help="No progress: no bars on a terminal; elsewhere (cron, a log file) no line as each video starts and ends.",
)
@click.option("--create-dirs", is_flag=True, help="Create the folder of --db if it does not exist.")
@_reports_errors
def process(
    videos: tuple[Path, ...],
    job_file: Path | None,
    database: Path | None,
    weights: Path | None,
    force: bool | None,
    as_json: bool,
    quiet: bool,
    create_dirs: bool,
) -> None:
    """Detect, track and count every vehicle in VIDEOS (files or folders) into the DuckDB file.

    Each video is one transaction: its rows appear together or not at all. A video already done with the
    same model and configuration is skipped; a changed detector, tracker or sampling setting (or --force)
    re-detects it and replaces its rows; a changed camera file or analytics setting only recomputes its events
    from the stored tracks ("re-analysed"). A video that cannot be read fails alone, with its error stored in
    the `videos` table, and the exit code is then 1.
    """
    from dataclasses import replace

    from app.errors import ConfigError, DatabaseError
    from app.job.driver import process_videos
    from app.values import VideoStatus

    config = job_config(job_file, tracks=True)
    if force:
        config = replace(config, force=True)
    if database is not None:
        _check_output_file(config.database, "--db", create_dirs)
    if weights is not None and not weights.is_file():  # the option wins over the job file: name the option
        raise ConfigError(f"--weights: file {weights} not found")
    report = process_videos(config, list(videos), sys.argv, progress=not quiet)
    rows: list[dict[str, Any]] = [
        {
            "video": str(o.video.path),
            "status": o.status,
            "tracks": o.tracks if o.status == VideoStatus.DONE else None,  # null: not tracked in this run
            "frames": (o.video.frames_decoded or 0) if o.status == VideoStatus.DONE else None,
            "wall_s": round(o.wall_s, 3),
            "error": o.error,
            "note": o.note,
            "seconds": {stage: round(v, 4) for stage, v in o.seconds.items()},
        }
        for o in report.outcomes
    ]
    lines = [f"{'video':<48} {'status':<11} {'tracks':>6} {'frames':>7} {'wall_s':>8}"]
    for r in rows:
        counts = ("-" if r["tracks"] is None else r["tracks"], "-" if r["frames"] is None else r["frames"])
        lines.append(
            f"{Path(r['video']).name[:48]:<48} {r['status']:<11} {counts[0]:>6} {counts[1]:>7} {r['wall_s']:>8.2f}"
        )
        if r["error"] or r["note"]:
            lines.append(f"    {r['error'] or r['note']}")
    summary = (
        f"run {report.run_id}: {report.count(VideoStatus.DONE)} done, {report.count(VideoStatus.REANALYSED)} "
        f"re-analysed (events from stored tracks), {report.count(VideoStatus.SKIPPED, VideoStatus.BUSY)} skipped, "
        f"{report.failed} failed -> {config.database}"
    )
    stopped_by = signal.Signals(report.interrupted_by).name if report.interrupted_by else None
    if stopped_by:
        summary += f"; stopped by {stopped_by}, {report.planned - len(rows)} video(s) left for the next run"
    lines.append(summary)
    stages = report.stage_seconds()
    if stages.get("wall"):
        lines.append("time: " + _stage_split(stages))
    payload = {
        "run_id": report.run_id,
        "database": str(config.database),
        "status": report.status,
        "interrupted_by": stopped_by,
        "videos_left": report.planned - len(rows) if stopped_by else 0,
        "videos": rows,
        "stage_seconds": {stage: round(v, 4) for stage, v in stages.items()},
    }
    _emit(as_json, payload, "\n".join(lines))
    detected = [o.video.video_id for o in report.outcomes if o.status == VideoStatus.DONE]
    try:  # after the summary: the run is done, whatever these reads meet
        _note_decisions_of_replaced_tracks(config.database, detected, config.lock_timeout_s)
        if report.count(VideoStatus.REANALYSED):  # a camera file changed: it may have renamed a reviewed line
            _note_reviews_of_lost_lines(config.database, None, config.lock_timeout_s)
    except DatabaseError as exc:
        click.echo(f"note: the stored reviews were not checked against this run's tracks: {exc}", err=True)
    sys.exit(report.exit_code)


def _stage_split(stages: dict[str, float]) -> str:
    """``decode 4% · detector 71% · ...`` of the videos' wall time (worker task plus storing its results).

    Decoding and detection run beside the tracker, and the detector in several lanes at once, so the stages'
    seconds can add to more than the wall time; the line then says so rather than show shares past 100 %."""
    whole = stages["wall"] + stages.get("database", 0.0)
    used = [name for name in STAGES if stages.get(name, 0.0) > 0]
    summed = sum(stages[name] for name in used)
    if summed <= whole:
        return f"{whole:.1f} s in videos: " + " · ".join(f"{name} {100 * stages[name] / whole:.0f}%" for name in used)
    parts = " · ".join(f"{name} {stages[name]:.1f} s" for name in used)
    return f"{whole:.1f} s in videos: {parts} (stages ran side by side: {summed:.1f} s of work in all)"


@main.command()
@click.option("--detections", required=True, type=_EXISTING, help="A MOTChallenge det file or a folder of them.")
@click.option("--out", required=True, type=_PATH, help="Folder for the MOTChallenge track files.")
@click.option("--fps", type=float, default=10.0, show_default=True, help="Frame rate of the sequences.")
@setting("tracker.kf", "--kf", type=click.Choice(["xywh", "xyah"]), help="Kalman state (default xywh, the paper's).")
@setting(
    "tracker.preset",
    "--preset",
    type=click.Choice(TRACKER_PRESETS),
    help="Tracker preset, as process: counting (default), moving (a camera that moves) or paper (DeepSORT exactly "
    "as in paper 5.1).",
)
@setting(
    "tracker.min_conf",
    "--conf",
    "--min-conf",
    "min_conf",
    type=float,
    help="Detections at or above this start and confirm tracks (0.5); counting also uses boxes down to --low-conf.",
)
@setting("tracker.low_conf", "--low-conf", type=float, help="counting: floor of the low-confidence pass (0.1).")
@setting(
    "tracker.n_init",
    "--n-init",
    type=int,
    help="Hits before a track is confirmed (counting 3 and 0.6 s of them, paper 6).",
)
@setting("tracker.max_age", "--max-age", type=int, help="paper: missed frames before a track is deleted (30).")
@setting(
    "tracker.max_age_s",
    "--max-age-s",
    type=float,
    help="Seconds a track lives unseen (counting 0.5, parked vehicles 300); with paper it replaces --max-age.",
)
@setting(
    "tracker.refine",
    "--refine/--no-refine",
    default=None,
    help="counting: batch linking of fragments (default on).",
)
@click.option("--job", "job_file", type=_PATH, help="Take the tracker parameters from this job file.")
@click.option("--json", "as_json", is_flag=True, help="Print results as JSON.")
@_reports_errors
def track(
    detections: Path,
    out: Path,
    fps: float,
    job_file: Path | None,
    as_json: bool,
) -> None:
    """Track detections from MOTChallenge det files; write MOTChallenge track files (one per sequence).

    Runs the same tracker as `process` (same presets and job-file [tracker] settings, batch refinement
    included), so scores of these files measure what the nightly job stores. Input lines are
    `frame,-1,x,y,w,h,score,class,...` (frames 1-based); output lines are `frame,id,x,y,w,h,score,class,-1,-1`,
    points the refinement interpolated included (score 0).
    """
    from app.track.mot_tracking import track_path

    config = job_config(job_file, tracks=True)
    results = track_path(detections, out, config.tracker, fps)
    width = max([8, *(len(r.sequence) for r in results)])
    lines = [f"{'sequence':<{width}} {'frames':>7} {'tracks':>7} {'frames/s':>10}"]
    for r in results:
        lines.append(f"{r.sequence:<{width}} {r.frames:>7} {r.tracks:>7} {r.frames_per_s:>10.0f}")
    _emit(as_json, [r.to_dict() for r in results], "\n".join(lines))


@main.group()
def db() -> None:
    """Create, migrate and inspect the DuckDB file."""


@db.command("upgrade")
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--create-dirs", is_flag=True, help="Create the folder of --db if it does not exist.")
@_reports_errors
def db_upgrade(database: Path, create_dirs: bool) -> None:
    """Create the schema or migrate it to the newest version (Alembic)."""
    from app.store.database import Database

    if not database.exists():  # a new file: refuse a typo's folder; an existing one is Database's to check
        _check_output_file(database, "--db", create_dirs)
    store = Database(database)
    store.upgrade()
    click.echo(f"{database}: schema at revision {store.current_revision()}")


@db.command("status")
@click.argument("videos", nargs=-1, type=_PATH)
@click.option("--job", "job_file", type=_PATH, help="Job file: its database, and its input folders for pending files.")
@setting(
    "output.database", "--db", "database", type=_PATH, help="DuckDB file (default: the job's, else traffic.duckdb)."
)
@click.option("--json", "as_json", is_flag=True)
@_reports_errors
def db_status(videos: tuple[Path, ...], job_file: Path | None, as_json: bool) -> None:
    """Videos by status (pending, done, failed with reasons, processing) and the last runs.

    Pending: files under VIDEOS, or under the job's input folders, that the database does not know yet.
    """
    from app.job.status import job_status
    from app.values import RunStatus

    config = job_config(job_file)
    summary = job_status(config, list(videos))
    lines = [
        f"{config.database}: schema revision {summary['revision']}"
        if summary["revision"] is not None
        else f"{config.database}: no database yet (the first `traffic-job process` creates it)"
    ]
    if summary["pending"] is not None:
        lines.append(f"  {'pending':<11} {summary['pending']}")
    lines += [f"  {status:<11} {count}" for status, count in summary["videos_by_status"].items()]
    if summary["pruned"]:
        has = "has its" if summary["pruned"] == 1 else "have their"
        lines.append(
            f"  of the done, {summary['pruned']} {has} track points pruned (`db prune`): their events are kept, but "
            "analyze and a camera-file change can no longer recompute them"
        )
    lines += [f"  pending: {path}" for path in summary["pending_files"]]
    lines += [
        f"  same file as a stored video: {copy['path']} (stored as {copy['stored_as']}, {copy['status']})"
        for copy in summary["copies"]
    ]
    for failed in summary["failed"]:
        error = failed["error"] or ""
        reason = error[len(failed["path"]) + 2 :] if error.startswith(f"{failed['path']}: ") else error
        lines.append(f"  failed: {failed['path']}: {reason}")  # errors name their file already
    for held in summary["processing"]:
        lines.append(
            f"  processing: {held['path']}: pid {held['owner_pid']} on {held['owner_host']} (run {held['run_id']})"
            + ("" if held["owner_alive"] else " (its process is gone: the next run takes it over)")
        )
    for run in summary["runs"]:
        counts = (run[f"videos_{name}"] for name in ("ok", "failed", "skipped"))
        ok, failed, skipped = ("-" if n is None else n for n in counts)
        dead_run = run["status"] == RunStatus.RUNNING and not run["owner_alive"]
        dead = " (its process is gone: the next run closes it)" if dead_run else ""
        lines.append(
            f"  run {run['run_id']} {run['started_at']} {run['status']}{dead}: "
            f"{ok} ok, {failed} failed, {skipped} skipped"
        )
    _emit(as_json, summary, "\n".join(lines))


@main.group("eval")
def eval_group() -> None:
    """Score tracks and detections against ground truth."""


@eval_group.command("mot")
@click.option(
    "--gt",
    required=True,
    type=_EXISTING,
    help="Folder of ground truth, per sequence <seq>/gt/gt.txt, <seq>/gt.txt or <seq>.txt.",
)
@click.option("--pred", required=True, type=_EXISTING, help="Folder of tracks, per sequence <seq>.txt (MOTChallenge).")
@click.option(
    "--missing-as-empty",
    is_flag=True,
    help="Score a sequence without a prediction file as found nothing (else refused).",
)
@click.option("--json", "as_json", is_flag=True)
@_reports_errors
def eval_mot(gt: Path, pred: Path, missing_as_empty: bool, as_json: bool) -> None:
    """MOTA, MOTP, IDF1, IDSW, Frag, MT, ML and HOTA per sequence and overall (IoU 0.5)."""
    from app.evaluate.mot import evaluate_dirs, format_table

    results = evaluate_dirs(gt, pred, missing_as_empty=missing_as_empty)
    _emit(as_json, results, format_table(results))


@main.command()
@click.option(
    "--out",
    "out_dir",
    type=_PATH,
    default=Path("demo-out"),
    show_default=True,
    help="Output folder: a new or empty one, or an earlier demo's (replaced).",
)
@click.option("--duration", type=float, default=60.0, show_default=True, help="Clip length in seconds.")
@click.option("--seed", type=int, default=None, help="Scene seed (default: one the demo models never saw).")
@click.option(
    "--detector",
    type=click.Choice(["model", "noisy-gt"]),
    default="model",
    show_default=True,
    help="model: the bundled demo detector; noisy-gt: ground truth with dropped and jittered boxes.",
)
@click.option("--reid", type=click.Choice(["none", "resnet36"]), default="none", show_default=True)
@click.option(
    "--precision",
    type=click.Choice(["auto", "float32", "bfloat16"]),
    default="auto",
    show_default=True,
    help="The detector network's arithmetic (auto: bfloat16 where the CPU has it).",
)
@click.option(
    "--preset", type=click.Choice(["counting", "paper"]), default="counting", show_default=True, help="Tracker preset."
)
@click.option("--json", "as_json", is_flag=True)
@click.option("--quiet", is_flag=True, help="No progress bars.")
@_reports_errors
def demo(
    out_dir: Path,
    duration: float,
    seed: int | None,
    detector: str,
    reid: str,
    precision: str,
    preset: str,
    as_json: bool,
    quiet: bool,
) -> None:
    """Render a synthetic road clip with exact ground truth, run the full job on it, and score the result.

    Prints MOTA/IDF1/HOTA of the tracks stored in the database and the line-count error against the ground
    truth. The bundled demo models know only synthetic scenes: for real footage import official YOLOv5 weights
    (`traffic-job detector import yolov5s.pt --out W`) or train your own (`traffic-job detector train`).
    """
    from app.job.demo import DEMO_SEED, format_demo, run_demo

    seed = DEMO_SEED if seed is None else seed
    result = run_demo(out_dir, duration, seed, detector, reid, progress=not quiet, precision=precision, preset=preset)
    _emit(as_json, result.to_dict(), format_demo(result))


@main.command()
@click.option("--db", "database", type=_EXISTING, default=Path("traffic.duckdb"), show_default=True)
@click.option("--zones", "zones_dir", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True)
@click.option("--camera", help="Only this camera's videos.")
@click.option("--job", "job_file", type=_PATH, help="Take the analytics parameters from this job file.")
@click.option("--json", "as_json", is_flag=True)
@click.option("--quiet", is_flag=True)
@_reports_errors
def analyze(
    database: Path, zones_dir: Path, camera: str | None, job_file: Path | None, as_json: bool, quiet: bool
) -> None:
    """Recompute crossings, dwell visits and movements from stored tracks (after a zone change).

    Detection and tracking are not rerun; each video's events are replaced in one transaction.
    """
    from app.job.reanalysis import analyze_stored

    config = job_config(job_file)
    results = analyze_stored(database, zones_dir, config.analytics, camera, progress=not quiet)
    payload = [
        {"video_id": r.video.video_id, "camera_id": r.video.camera_id, "path": str(r.video.path)}
        | {"crossings": r.crossings, "visits": r.visits, "movements": r.movements, "skipped": r.error}
        for r in results
    ]
    lines = [f"{'video':<48} {'camera':<12} {'crossings':>9} {'visits':>7} {'movements':>9}"]
    for r in results:
        counts = (r.crossings, r.visits, r.movements) if r.crossings >= 0 else ("-", "-", "-")
        lines.append(
            f"{r.video.path.name[:48]:<48} {r.video.camera_id:<12} {counts[0]:>9} {counts[1]:>7} {counts[2]:>9}"
        )
        lines += [f"    skipped: {r.error}"] if r.error else []
    skipped = sum(1 for r in results if r.error)
    lines.append(f"{len(results) - skipped} video(s) re-analysed" + (f", {skipped} skipped" if skipped else ""))
    _emit(as_json, payload, "\n".join(lines))
    _note_reviews_of_lost_lines(database, camera, config.lock_timeout_s)
    _note_kept_crossings_of_gone_lines(database, camera, config.lock_timeout_s)


def _note_kept_crossings_of_gone_lines(database: Path, camera: str | None, lock_timeout_s: float) -> None:
    """Say which lines a camera file edit left counted only by pruned videos, whose events no analyze can move."""
    from app.store import queries
    from app.store.database import Database

    store = Database(database, lock_timeout_s=lock_timeout_s, read_only=True)
    for row in store.run(queries.kept_crossings_of_gone_lines, camera):
        click.echo(
            f"note: camera {row['camera_id']}: {row['crossings']} crossing(s) of {row['videos']} pruned video(s) stay "
            f"on line {row['line_id']!r}, which its camera file no longer has (their points are gone, so they cannot "
            "be recomputed): the reports list that line beside the camera file's",
            err=True,
        )


def _plural(n: int, noun: str) -> str:
    """``1 line``, ``2 lines``, ``0 lines``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _note_decisions_of_replaced_tracks(database: Path, video_ids: list[int], lock_timeout_s: float) -> None:
    """Say which videos this run detected again over a person's reviews or labels: the new tracks replaced the
    ones they were made on, so they no longer apply (a changed setting, weights or sampling rate re-detects)."""
    from app.store import reviews
    from app.store.database import Database

    if not video_ids:
        return
    store = Database(database, lock_timeout_s=lock_timeout_s, read_only=True)
    for row in store.run(reviews.decisions_of_replaced_tracks, video_ids):
        made = " and ".join(
            f"{n} {what}" for n, what in ((row["reviews"], "crossing review(s)"), (row["labels"], "label(s)")) if n
        )
        click.echo(
            f"note: {row['path']}: detected and tracked again, so {made} made on its earlier tracks no longer "
            "apply (its tracks are new); review or label it again in `traffic-job ui`",
            err=True,
        )


def _note_reviews_of_lost_lines(database: Path, camera: str | None, lock_timeout_s: float) -> None:
    """Say which reviews a camera file edit left on lines it no longer has: their crossings are gone."""
    from app.store import reviews
    from app.store.database import Database

    store = Database(database, lock_timeout_s=lock_timeout_s, read_only=True)
    for row in store.run(reviews.reviews_of_lost_lines, camera):
        twice = f", {row['duplicates']} of them 'counted twice', which no longer apply" if row["duplicates"] else ""
        click.echo(
            f"note: camera {row['camera_id']}: {row['reviews']} review(s) of crossings of line {row['line_id']!r}, "
            f"which its camera file no longer has{twice}; verdicts on the vehicles (confirmed, re-classed, not a "
            "vehicle) still hold at every line they cross, a renamed one too, but its crossings count as not "
            "reviewed: review them again in `traffic-job ui`",
            err=True,
        )


_REPORT_FORMATS = {".csv": "csv", ".html": "html", ".png": "png"}
_REPORT_OPTIONS_USED_BY = {"interval": ("flows", "summary"), "per": ("flows",), "only_recorded": ("flows",)}
"""The reports each option that not every report uses applies to: given to another, a note says it has no effect
(a script may pass the same options to every report)."""


@main.command()
@click.argument("kind", type=click.Choice(["flows", "movements", "dwell", "speeds", "summary", "accuracy"]))
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--camera", help="Only this camera.")
@click.option("--from", "start", help="Start (ISO 8601 date or time, UTC).")
@click.option("--to", "end", help="End (ISO 8601; a bare date includes that whole day).")
@click.option(
    "--interval", default="15min", show_default=True, help="Interval for flows and summary: 15, 15min, 1h, 1d."
)
@click.option("--format", "fmt", type=click.Choice(["csv", "html", "png"]), help="Default: from the --out suffix.")
@click.option(
    "--per",
    type=click.Choice(["hour", "interval"]),
    default="hour",
    show_default=True,
    help="Flow plots: vehicles per hour of recorded video, or per interval as counted.",
)
@click.option("--only-recorded", is_flag=True, help="Flows: leave out intervals without any video.")
@click.option(
    "--out", type=_PATH, help="Output file: .csv, .html or .png (required; report accuracy --json may leave it out)."
)
@click.option("--create-dirs", is_flag=True, help="Create the folder of --out if it does not exist.")
@click.option("--json", "as_json", is_flag=True, help="accuracy: print its tables as JSON.")
@_reports_errors
def report(
    kind: str,
    database: Path,
    camera: str | None,
    start: str | None,
    end: str | None,
    interval: str,
    fmt: str | None,
    per: str,
    only_recorded: bool,
    out: Path | None,
    create_dirs: bool,
    as_json: bool,
) -> None:
    """Traffic-engineering reports: flows per interval and direction (a column per class and a total),
    turning movements (O-D matrix), dwell statistics, speeds (mean, p15, p50, p85, max per direction and class)
    and a summary with peak hour and peak-hour factor.

    --format html writes the KIND report as one self-contained HTML file with its plots (flows per line and
    direction with video coverage, O-D heat map, dwell or speed histograms, or for the summary the trajectories
    over a frame of the camera) and its table. --format png plots flows or movements.

    accuracy: manual counts (`traffic-job audit import`) against the tool's counts per window, line and direction
    or turning movement, and class, with error, error % and an exact 95 % Poisson interval of counted / manual, and
    the class confusion of reviewed crossings (docs/verified-counts.md). The HTML flows report shows each camera's
    audited accuracy.
    """
    from app import report as reports
    from app.errors import ConfigError
    from app.report.html_report import WIDENED, widened
    from app.report.source import report_period

    context = click.get_current_context()
    for name, kinds in _REPORT_OPTIONS_USED_BY.items():
        if kind not in kinds and context.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
            option = "--" + name.replace("_", "-")
            only = f"the {' and '.join(kinds)} report{'s do' if len(kinds) > 1 else ' does'}"
            click.echo(f"note: {option}: report {kind} does not use it (only {only})", err=True)
    if kind == "accuracy":
        return report_accuracy(database, camera, start, end, out, fmt, as_json, create_dirs)
    if as_json:
        raise ConfigError(f"--json: report {kind} writes its figures to --out only (report accuracy prints them)")
    if out is None:
        raise click.UsageError("Missing option '--out'.")

    suffix = out.suffix.lower()
    if suffix not in _REPORT_FORMATS:
        raise ConfigError(f"--out: {out} must end in .csv, .html or .png")
    fmt = fmt or _REPORT_FORMATS[suffix]
    if _REPORT_FORMATS[suffix] != fmt:
        raise ConfigError(f"--out: {out} does not end in .{fmt} as --format {fmt} writes")
    if fmt == "png" and not reports.REPORTS[kind].plot:
        raise ConfigError(f"--format png: no plot for a {kind} report (flows and movements have one; try .html)")
    _check_output_file(out, "--out", create_dirs)
    if fmt == "html":
        reports.write_html(
            database,
            out,
            kind,
            camera=camera,
            start=start,
            end=end,
            interval_min=interval,
            per=per,
            only_recorded=only_recorded,
        )
        click.echo(f"wrote {out}")
        return
    table = reports.REPORTS[kind].table(
        database, camera=camera, start=start, end=end, interval_min=interval, only_recorded=only_recorded
    )
    if fmt == "png":
        reports.write_png(table, out, per)
    else:
        reports.write_csv(table, out)
    click.echo(f"wrote {out} ({len(table)} rows)")
    if kind in WIDENED:
        minutes = reports.parse_interval(interval)
        if asked := widened(table.params, *report_period(start, end), minutes).strip(" ()"):
            click.echo(f"note: the {kind} report counts whole intervals: {asked}", err=True)
    if kind == "speeds" and not len(table):
        click.echo(
            "note: no crossing of this period has a speed: none was counted in it, or its cameras are not "
            "calibrated (speeds are measured only on calibrated cameras: calibration in the camera file, "
            "docs/tracking-and-counting.md#speeds)",
            err=True,
        )
    if table.params.get("dropped_speeds"):
        click.echo(
            f"note: {table.params['dropped_speeds']} crossings have no speed in it: measured faster than "
            "[analytics] max_speed_kmh (see line_crossings.dropped_speed_kmh)",
            err=True,
        )
    if kind == "speeds":
        from app.report.speeds import speed_warning_lines

        for line in speed_warning_lines(table.params):
            click.echo(f"warning: {line}", err=True)


@main.group()
def zones() -> None:
    """Check and preview camera files (zones/<camera>.yaml)."""


@zones.command("validate")
@click.argument("files", nargs=-1, required=True, type=_PATH)
@_reports_errors
def zones_validate(files: tuple[Path, ...]) -> None:
    """Validate camera files, or every ``*.yaml`` of a zones folder; prints one line per file, the first problem
    of a bad one (exit 2).

    A calibrated camera also gets the calibration's reprojection error on the ground, in metres, and a warning
    (exit 0) for a horizon inside the frame and for each count line mostly outside the calibration points' area,
    beyond the horizon, or where a pixel is over a metre of road (speeds there are unreliable). A file not named
    for its camera gets a warning too: the job finds a camera's file as ``<zones>/<camera>.yaml``.
    """
    from app.analytics.calibration import calibration_summary, calibration_warnings
    from app.analytics.zones import border_line_warnings
    from app.camera_file import load_zones
    from app.errors import ConfigError

    bad = 0
    for path in _camera_files(files):
        try:
            z = load_zones(path)
        except ConfigError as exc:
            bad += 1
            click.echo(f"error: {exc}", err=True)
            continue
        click.echo(
            f"{path}: ok ({_plural(len(z.lines), 'line')}, {_plural(len(z.polygons), 'polygon')}, "
            f"frame {z.frame_size[0]}x{z.frame_size[1]})"
        )
        if z.camera != path.stem:
            click.echo(
                f"warning: {path}: its camera is {z.camera!r}, but the job finds a camera's file by its name "
                f"({z.camera}.yaml), so no video is counted with this one",
                err=True,
            )
        if not z.lines and not z.polygons:
            click.echo(
                f"warning: {path}: no lines and no polygons: its camera's videos are tracked, but nothing is counted "
                "(process and analyze clear the counts stored for it)",
                err=True,
            )
        if z.calibration is not None:
            click.echo(f"  {calibration_summary(z.calibration)}")
        lines = [(line.id, line.points) for line in z.lines]
        for warning in [*border_line_warnings(z), *calibration_warnings(z.calibration, z.frame_size, lines)]:
            click.echo(f"warning: {path}: {warning}", err=True)
    if bad:
        sys.exit(2)


def _camera_files(paths: tuple[Path, ...]) -> list[Path]:
    """``paths`` with each folder replaced by its ``*.yaml`` files, in name order; ConfigError for a folder with
    none."""
    from app.errors import ConfigError

    files: list[Path] = []
    for path in paths:
        if not path.is_dir():
            files.append(path)
            continue
        found = sorted(p for p in path.iterdir() if p.suffix == ".yaml" and p.is_file())
        if not found:
            raise ConfigError(f"{path}: no camera file (*.yaml) in this folder")
        files.extend(found)
    return files


@zones.command("preview")
@click.argument("camera_file", type=_EXISTING)
@click.argument("video", required=False, type=_EXISTING)
@click.option("--out", type=_PATH, default=Path("preview.png"), show_default=True)
@click.option(
    "--frame",
    "frame_index",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Frame of VIDEO to draw on (0 is the first).",
)
@_reports_errors
def zones_preview(camera_file: Path, video: Path | None, out: Path, frame_index: int) -> None:
    """Draw the lines (ids, direction arrows and names) and polygons over a frame of VIDEO (or a blank frame);
    for a calibrated camera also its calibration points and a 10 m grid on the ground."""
    from app.camera_file import load_zones
    from app.errors import ConfigError
    from app.report import grab_frame, preview_zones

    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise ConfigError(f"--out: {out} must end in .png or .jpg (the image formats a preview writes)")
    zones = load_zones(camera_file)
    frame = grab_frame(video, frame_index) if video else None
    if video and frame is None:
        raise ConfigError(f"{video}: no frame {frame_index} to draw on (not a video, or it has fewer frames)")
    preview_zones(zones, frame, out)
    click.echo(f"wrote {out}")


@main.command()
@click.argument("video", type=_EXISTING)
@click.option("--db", "database", type=_EXISTING, default=Path("traffic.duckdb"), show_default=True)
@click.option(
    "--zones",
    "zones_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="The video's camera file to draw (a file, zones/<camera>.yaml; default: the zones stored for it).",
)
@click.option("--out", type=_PATH, default=Path("annotated.mp4"), show_default=True)
@click.option("--create-dirs", is_flag=True, help="Create the folder of --out if it does not exist.")
@_reports_errors
def render(video: Path, database: Path, zones_file: Path | None, out: Path, create_dirs: bool) -> None:
    """Write VIDEO with its stored tracks drawn: boxes, ids, classes, zones and live counts per line."""
    from app.camera_file import load_zones
    from app.errors import ConfigError
    from app.report import render_video

    if out.suffix.lower() not in (".mp4", ".avi"):
        raise ConfigError(f"--out: {out} must end in .mp4 or .avi (the video formats render writes)")
    _check_output_file(out, "--out", create_dirs)
    result = render_video(video, database, out, zones=load_zones(zones_file) if zones_file else None)
    click.echo(f"wrote {result.path} ({result.frames} frames, {result.tracks} tracks)")


@db.command("import-tracks")
@click.argument("mot_file", type=_EXISTING)
@click.option("--camera", required=True, help="Camera id the tracks belong to.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), required=True, help="Frame rate of the tracks.")
@click.option("--start", help="Recording start, ISO 8601 (UTC); default: the file's modification time.")
@setting(
    "output.database",
    "--db",
    "database",
    type=_PATH,
    expose_value=True,
    help="DuckDB file to write (default: the job's, else traffic.duckdb).",
)
@setting(
    "output.zones",
    "--zones",
    "zones_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Folder of camera files (default: the job's).",
)
@click.option("--job", "job_file", type=_PATH, help="Job file: its analytics settings, database and camera files.")
@_reports_errors
def db_import_tracks(
    mot_file: Path, camera: str, fps: float, start: str | None, database: Path | None, job_file: Path | None
) -> None:
    """Load tracks made elsewhere (MOTChallenge `frame,id,x,y,w,h,score,class,...`) so analytics run on them."""
    from datetime import datetime

    from app.errors import ConfigError
    from app.job.import_tracks import import_tracks

    if start is None:
        when = datetime.fromtimestamp(mot_file.stat().st_mtime, UTC).replace(tzinfo=None)
    else:
        try:
            when = datetime.fromisoformat(start)
        except ValueError:
            raise ConfigError(f"--start: {start!r} is not an ISO 8601 date/time") from None
    config = job_config(job_file)
    result = import_tracks(
        config.database, mot_file, camera, fps, when, config.zones_dir, config.analytics,
        log=lambda message: click.echo(message, err=True),
    )  # fmt: skip
    click.echo(
        f"{mot_file}: {result.tracks} tracks, {result.points} points, {result.crossings} crossings "
        f"-> {database or config.database} (video_id {result.video.video_id})"
    )


@main.command()
@click.argument("source", type=_EXISTING)
@click.option(
    "--weights", required=True, type=_EXISTING, help="Detector weights (ours, official YOLOv5 .pt, or .onnx)."
)
@click.option("--out", required=True, type=_PATH, help="Folder for the MOTChallenge det files.")
@setting(
    "detector.conf_threshold",
    "--conf",
    type=click.FloatRange(0, 1),
    default=0.5,
    show_default=True,
    help="Confidence threshold. 0.1 keeps the boxes that process hands the counting tracker (its low-confidence "
    "pass), for det files that track or process --detections should track as process does.",
)
@setting(
    "detector.img_size", "--img-size", type=int, help="Letterbox size (multiple of 32); default: the weights' own."
)
@_OWN_SIZE
@setting("detector.backend", "--backend", type=click.Choice(["torch", "onnx"]), default="torch", show_default=True)
@setting("detector.device", "--device", default="cpu", show_default=True, help="cpu or cuda[:N].")
@setting("video.sample_fps", "--sample-fps", type=SAMPLE_RATE, help="Frames per second to detect, or 'native'.")
@click.option("--job", "job_file", type=_PATH, help="Take the detector settings and sampling rate from this job file.")
@_reports_errors
def detect(source: Path, weights: Path, out: Path, job_file: Path | None) -> None:
    """Detect vehicles in a video, a folder of videos or a folder of images; write one det file each.

    Lines are `frame,-1,x,y,w,h,score,class,-1,-1` (frames 1-based; classes car 0, bus 1, truck 2, van 3). A
    folder of images is one sequence: its frames are the images in natural name order (frame_2 before frame_10),
    numbered 1, 2, ... by position, every image detected. In a folder of videos a video that cannot be read fails
    alone (exit 1). With --job, the job file's [detector] and [video] sample_fps settings replace the defaults
    shown here; the options given still win.
    """
    from app.detect.detector import load_detector
    from app.detect.source import detect_source

    config = job_config(job_file)
    detector = load_detector(weights, config.detector)
    results = detect_source(
        source, detector, out, sample_fps=config.video.sample_fps, log=lambda message: click.echo(message, err=True)
    )
    for done in results:
        if done.error is None:
            click.echo(f"wrote {done.det_file}")
        else:
            click.echo(f"failed {done.source}: {done.error}", err=True)
    if any(done.error is not None for done in results):
        sys.exit(1)


@main.group()
def detector() -> None:
    """Import, export, train and evaluate detector weights."""


@detector.command("import")
@click.argument("checkpoint", type=_EXISTING)
@click.option("--out", required=True, type=_PATH, help="Where to write the traffic-job checkpoint.")
@_reports_errors
def detector_import(checkpoint: Path, out: Path) -> None:
    """Convert an official YOLOv5 v6/v7 .pt checkpoint to a traffic-job checkpoint.

    The file is read with a restricted unpickler: only an allow-list of classes is resolved (to inert
    stand-ins) and nothing in the file is executed; anything else is refused.
    """
    from app.detect.weights_file import convert_weights

    _check_output_file(out, "--out", create_dirs=True)
    converted = convert_weights(checkpoint, out)
    click.echo(f"wrote {out}: {converted.architecture}, {len(converted.class_names)} classes")


@detector.command("export-onnx")
@click.argument("weights", type=_EXISTING)
@click.option("--out", required=True, type=_PATH)
@click.option("--img-size", type=int, default=640, show_default=True)
@_reports_errors
def detector_export_onnx(weights: Path, out: Path, img_size: int) -> None:
    """Export weights to ONNX (dynamic batch and input size) for the ONNX Runtime backend.

    The graph ends at the head's raw map of each pyramid level; traffic-job decodes the boxes from them."""
    from app.config import img_size_problem
    from app.detect.onnx_export import export_onnx
    from app.errors import ConfigError

    if problem := img_size_problem(img_size):
        raise ConfigError(f"--img-size: {img_size} {problem}")
    _check_output_file(out, "--out", create_dirs=True)
    click.echo(f"wrote {export_onnx(weights, out, img_size)}")


@detector.command("convert")
@click.argument("kind", type=click.Choice(["voc", "visdrone"]))
@click.argument("src", type=_EXISTING)
@click.argument("dst", type=_PATH)
@click.option("--val-fraction", type=click.FloatRange(0, 1), default=0.1, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@_reports_errors
def detector_convert(kind: str, src: Path, dst: Path, val_fraction: float, seed: int) -> None:
    """Convert a Pascal VOC XML or VisDrone-DET dataset to YOLO txt (classes car, bus, truck, van) + DATA.yaml.

    A bad or partial annotation line is an error naming the file and line; nothing is silently dropped.
    """
    from app.train.convert import convert

    report = convert(kind, src, dst, val_fraction=val_fraction, seed=seed)
    click.echo(f"wrote {report.data_yaml}: images {report.images}, boxes {dict(report.boxes)}")
    if report.dropped:
        click.echo(f"  dropped non-vehicle objects per source class: {dict(report.dropped)}")


@detector.command("train")
@click.option("--data", "data_yaml", required=True, type=_EXISTING, help="DATA.yaml of a YOLO-txt dataset.")
@click.option("--model", default="yolov5s-aifi", show_default=True, help="yolov5n|s|m[-aifi].")
@click.option("--weights", type=_EXISTING, help="Initial weights (ours or official YOLOv5; AIFI starts fresh).")
@click.option("--epochs", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--batch", type=click.IntRange(min=1), default=16, show_default=True)
@click.option("--img-size", type=int, default=640, show_default=True)
@click.option("--device", default="cpu", show_default=True)
@click.option("--out", "out_dir", type=_PATH, default=Path("runs/detector"), show_default=True)
@click.option("--resume", is_flag=True, help="Continue from OUT/last_state.pt.")
@click.option("--optimizer", type=click.Choice(["SGD", "AdamW"]), default="SGD", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@_reports_errors
def detector_train(
    data_yaml: Path,
    model: str,
    weights: Path | None,
    epochs: int,
    batch: int,
    img_size: int,
    device: str,
    out_dir: Path,
    resume: bool,
    optimizer: str,
    seed: int,
) -> None:
    """Train a detector: mosaic/HSV/flip augmentation, YOLOv5 anchor matching, CIoU + BCE losses, EMA, cosine
    schedule with warm-up, per-epoch AP50 validation; writes OUT/best.pt and OUT/last.pt (resumable)."""
    from app.config import Hyper
    from app.train.detector import train_detector

    best = train_detector(
        data_yaml,
        model=model,
        weights=weights,
        epochs=epochs,
        batch=batch,
        img_size=img_size,
        device=device,
        out_dir=out_dir,
        resume=resume,
        hyper=Hyper(optimizer=optimizer),
        seed=seed,
    )
    click.echo(f"wrote {best}")


@detector.command("eval")
@click.option("--weights", required=True, type=_EXISTING)
@click.option("--data", "data_yaml", required=True, type=_EXISTING, help="DATA.yaml of a YOLO-txt dataset.")
@click.option("--split", default="val", show_default=True)
@setting(
    "detector.img_size", "--img-size", type=int, help="Letterbox size (multiple of 32); default: the weights' own."
)
@setting("detector.conf_threshold", "--conf", type=click.FloatRange(0, 1), default=0.001, show_default=True)
@setting("detector.iou_threshold", "--iou", type=click.FloatRange(0, 1), default=0.6, show_default=True)
@click.option("--plots", type=_PATH, help="Folder for a PR-curve PNG per class.")
@click.option("--job", "job_file", type=_PATH, help="Take the detector settings from this job file.")
@click.option("--json", "as_json", is_flag=True)
@_reports_errors
def detector_eval(
    weights: Path, data_yaml: Path, split: str, plots: Path | None, job_file: Path | None, as_json: bool
) -> None:
    """Precision, recall, AP50 and AP50:95 per class and mean (COCO 101-point), as in the paper's Table 6.

    With --job, the job file's [detector] settings replace the defaults shown here; the options given still win.
    """
    from app.detect.detector import load_detector
    from app.evaluate.detection import plot_pr_curves
    from app.train.validate import evaluate_detector

    config = job_config(job_file)
    result = evaluate_detector(load_detector(weights, config.detector), data_yaml, split=split)
    if plots is not None:
        plot_pr_curves(result, plots)
    summary = {k: v for k, v in result.items() if k != "curves"}

    def cell(value: float | None, width: int) -> str:
        return f"{value:>{width}.3f}" if value is not None else f"{'-':>{width}}"

    lines = [f"{'class':<8} {'P':>6} {'R':>6} {'AP50':>6} {'AP50:95':>8}"]
    for name, row in [*summary["classes"].items(), ("all", summary["mean"])]:
        lines.append(
            f"{name:<8} {cell(row['precision'], 6)} {cell(row['recall'], 6)} {cell(row['ap50'], 6)} "
            f"{cell(row['ap50_95'], 8)}"
        )
    _emit(as_json, summary, "\n".join(lines))


main.add_command(reid)
main.add_command(ui)
main.add_command(classify)
main.add_command(audit)
main.add_command(labels)
db.add_command(db_prune)
eval_group.add_command(eval_ablation)


def run() -> None:
    """The ``traffic-job`` console script and ``python -m app``: :func:`main`, then an exit without a full
    garbage collection over every imported module.

    When the command is done, every object still alive is moved out of the collector's sight (:func:`gc.freeze`):
    the interpreter's teardown otherwise runs the collector over all of NumPy, SciPy, SQLAlchemy and the rest,
    0.3 s of every command on a 2-core CPU (a ``process`` of a short clip ends 3.0 s -> 2.7 s). Nothing is skipped:
    the commands close their files and databases themselves, and atexit handlers still run. Tests call
    :func:`main` (click's runner), which never freezes."""
    try:
        main(prog_name="traffic-job")
    finally:
        gc.freeze()


if __name__ == "__main__":
    run()
