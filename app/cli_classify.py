"""``traffic-job ui`` and ``traffic-job classify train|eval|apply``: labelling tracks and the vehicle-type classifier.

Thin wrappers like the rest of the command line; ``app.cli`` registers them (``main.add_command(ui)``,
``main.add_command(classify)``). A user mistake is one line on stderr and exit code 2.
"""

from __future__ import annotations

import getpass
import ipaddress
import socket
from pathlib import Path
from typing import TYPE_CHECKING

import click

from app import TRAINABLE_LABELS
from app.cli_common import check_output_file, emit, job_config, reports_errors, setting
from app.errors import ConfigError

if TYPE_CHECKING:
    from app.classify.classifier import TrackCrops

_FILE = click.Path(exists=True, dir_okay=False, path_type=Path)
_FOLDER = click.Path(exists=True, file_okay=False, path_type=Path)
_PATH = click.Path(path_type=Path)
_LOOPBACK = ("127.0.0.1", "localhost", "::1")
FEW_LABELS = 5
"""Labelled tracks of a class under which ``classify train`` says the classifier learnt from few (the learning
curve of docs/classifier.md starts there)."""


def _videos_option(command):
    return click.option(
        "--videos", "videos_dir", type=_FOLDER,
        help="Folder the videos are in now, if moved since processing (default: their stored paths).",
    )(command)  # fmt: skip


def _labelled_crops(
    database: Path, videos_dir: Path | None, size: int, classes: tuple[str, ...], margin: float
) -> tuple[TrackCrops, list[str]]:
    """The crops of the tracks of DATABASE labelled ``classes`` and their labels (:mod:`app.classify.labelled`),
    from the labels, video rows and track points read here through the store; a video whose file is missing is a
    warning on stderr."""
    from app.classify.labelled import labelled_crops
    from app.store import labels as label_store
    from app.store import results
    from app.store.database import Database

    db = Database(database, read_only=True)
    db.check_schema()
    with db.transaction() as connection:
        rows = label_store.labelled_tracks(connection, classes)
        videos = label_store.video_rows(connection, sorted({r["video_id"] for r in rows}))
    labels = {(r["video_id"], r["track_id"]): r["label"] for r in rows}
    return labelled_crops(
        labels,
        videos,
        lambda video_id: db.run(results.read_track_points, video_id),
        videos_dir,
        size,
        warn=lambda message: click.echo(f"warning: {message}", err=True),
        margin=margin,
    )


@click.command()
@click.option("--db", "database", type=_FILE, required=True, help="DuckDB file of processed videos.")
@click.option(
    "--zones", "zones_dir", type=_FOLDER, required=True, help="Folder of camera files (the only one written)."
)
@_videos_option
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to serve on; anything but loopback exposes the page (0.0.0.0 or ::: every interface, "
    "reached by the machine's own addresses).",
)
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True, help="0: any free port.")
@click.option("--user", help="Name stored with each label (default: the login name).")
@reports_errors
def ui(database: Path, zones_dir: Path, videos_dir: Path | None, host: str, port: int, user: str | None) -> None:
    """Serve the page for DB and the camera files in ZONES: label tracks, edit zones, review counted crossings and
    tally manual counts (docs/review-page.md)."""
    from werkzeug.serving import make_server

    from app.config import UiConfig
    from app.ui.server import create_app

    hosts: tuple[str, ...] = (*_LOOPBACK, "[::1]")
    every_interface = False
    if host not in _LOOPBACK:
        try:
            every_interface = ipaddress.ip_address(host).is_unspecified
        except ValueError:
            raise ConfigError(f"--host: {host!r} is not an IP address") from None
        click.echo(
            f"warning: serving on {host}: anyone who can reach this address can see your videos' crops; the page "
            "has no login, only a per-run token in the page itself",
            err=True,
        )
        hosts = (*hosts, host, f"[{host}]")
    config = UiConfig(database, zones_dir, videos_dir, user or getpass.getuser(), hosts, own_addresses=every_interface)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:  # bound here, not by Werkzeug, whose own failure is exit 1 after two lines of advice
        listener = socket.create_server(
            (host, port), family=family, dualstack_ipv6=family == socket.AF_INET6 and socket.has_dualstack_ipv6()
        )  # an IPv6 address also takes IPv4 where the system can, as the OS default Werkzeug binds with does
    except OSError as exc:
        raise ConfigError(f"--host/--port: cannot serve on {host} port {port}: {exc.strerror or exc}") from None
    with listener:
        server = make_server(host, port, create_app(config), threaded=True, fd=listener.fileno())
    shown = f"[{host}]" if ":" in host else host
    click.echo(f"traffic-job ui on http://{shown}:{server.port}/ (Ctrl+C to stop)")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        click.echo("stopped")
    finally:
        server.server_close()


@click.group()
def classify() -> None:
    """Vehicle-type classifier learnt from tracks labelled in `traffic-job ui`."""


@classify.command("train")
@click.option("--db", "database", type=_FILE, required=True)
@click.option("--out", type=_PATH, required=True, help="Checkpoint to write (e.g. types.pt).")
@_videos_option
@click.option("--epochs", type=click.IntRange(min=1), default=20, show_default=True)
@click.option(
    "--held-out",
    type=click.FloatRange(0, 0.9),
    default=0.25,
    show_default=True,
    help="Share of each class's labelled tracks kept out of training and evaluated.",
)
@click.option(
    "--min-tracks",
    type=click.IntRange(min=1),
    default=5,
    show_default=True,
    help="Labels with fewer tracks than this are left out of the classifier.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--create-dirs", is_flag=True, help="Create the folder of --out if it does not exist.")
@click.option(
    "--features",
    "features_weights",
    type=_FILE,
    help="Detector weights (e.g. the imported yolov5n) whose class scores, with each box's size against "
    "the camera's perspective, feed a linear classifier: the way for real footage and a few labels. "
    "Without it, a small CNN is trained from scratch (--epochs).",
)
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def classify_train(
    database: Path,
    out: Path,
    videos_dir: Path | None,
    epochs: int,
    held_out: float,
    min_tracks: int,
    seed: int,
    create_dirs: bool,
    features_weights: Path | None,
    as_json: bool,
) -> None:
    """Train the type classifier on the labelled tracks' crops and print the held-out confusion matrix.

    --out is checked before training (a folder, an unwritable file or a missing folder is refused at once).
    Classes with fewer than --min-tracks labelled tracks are left out; a track whose detector class the
    classifier does not know keeps it when the classifier is applied.
    """
    from app.classify.checkpoint import save_type_checkpoint
    from app.classify.features import FEATURE_INPUT_SIZE, FEATURE_MARGIN
    from app.classify.train import (
        INPUT_SIZE,
        format_confusion,
        select_tracks,
        train_feature_classifier,
        train_type_classifier,
    )  # fmt: skip
    from app.config import TypeTrainConfig
    from app.detect.weights_file import read_weights

    check_output_file(out, "--out", create_dirs)
    detector = None if features_weights is None else read_weights(features_weights)
    size, margin = (INPUT_SIZE, 0.0) if detector is None else (FEATURE_INPUT_SIZE, FEATURE_MARGIN)
    crops, labels = _labelled_crops(database, videos_dir, size, TRAINABLE_LABELS, margin)
    counts = {c: labels.count(c) for c in TRAINABLE_LABELS}
    classes = tuple(c for c in TRAINABLE_LABELS if counts[c] >= min_tracks)
    if len(classes) < 2:
        lower = ", or lower --min-tracks" if min_tracks > 1 else ""
        raise ConfigError(
            f"--db: labelled tracks per label {counts}: need at least two labels with {min_tracks} "
            f"track{'s' if min_tracks != 1 else ''} or more "
            f"(label more in `traffic-job ui`{lower})"
        )
    left_out = [f"{c} ({counts[c]})" for c in TRAINABLE_LABELS if 0 < counts[c] < min_tracks]
    if left_out:
        click.echo(
            f"note: left out, fewer than --min-tracks {min_tracks} labelled tracks: {', '.join(left_out)}; the "
            "classifier keeps the detector's class for them",
            err=True,
        )
    keep = [i for i, label in enumerate(labels) if label in classes]
    crops = select_tracks(crops, keep)
    labels = [labels[i] for i in keep]
    if detector is None:
        config = TypeTrainConfig(epochs=epochs, held_out=held_out, seed=seed)
        result = train_type_classifier(crops, labels, classes, config)
    else:
        result = train_feature_classifier(crops, labels, classes, detector, held_out, seed)
    save_type_checkpoint(result.checkpoint, out)
    payload = {
        "out": str(out), "classes": list(classes), "tracks": {c: labels.count(c) for c in classes},
        "crops": len(crops.crops), "kind": result.checkpoint.kind,
        "final_loss": round(result.losses[-1], 4) if result.losses else None,
        "held_out": None if result.evaluation is None else result.evaluation.to_json(),
    }  # fmt: skip
    held = len(result.held_out)
    text = [
        f"trained on {len(labels) - held} tracks, {held} more held out to score it ({len(crops.crops)} crops of "
        f"these {len(labels)} tracks), classes {', '.join(classes)} -> {out}"
    ]
    if result.evaluation is not None:
        text += [f"held-out tracks ({len(result.held_out)}):", format_confusion(result.evaluation)]
    else:
        text += ["no track held out (--held-out 0, or too few labels per class), so no held-out score"]
    few = {c: labels.count(c) for c in classes if labels.count(c) < FEW_LABELS}
    if few:
        click.echo(
            f"note: few labelled tracks: {', '.join(f'{c} {n}' for c, n in few.items())}. On the shared real clips "
            f"{FEW_LABELS} per class still put about 4 vehicles of other classes into a heavy class, 20 about 3 "
            "(docs/classifier.md, learning curve); a held-out score of a few tracks says little. Review more "
            "crossings of those classes in `traffic-job ui`",
            err=True,
        )
    emit(as_json, payload, "\n".join(text))


@classify.command("eval")
@click.option("--db", "database", type=_FILE, required=True, help="DuckDB file whose labelled tracks are the truth.")
@click.option("--model", type=_FILE, required=True, help="Type classifier checkpoint.")
@_videos_option
@click.option("--all-labelled", is_flag=True, help="Every labelled track, not only those held out in training.")
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def classify_eval(database: Path, model: Path, videos_dir: Path | None, all_labelled: bool, as_json: bool) -> None:
    """Per-track confusion matrix, precision and recall of the classifier on labelled tracks.

    By default the tracks held out when the checkpoint was trained on this database; with --all-labelled (or a
    database the classifier never saw) every labelled track. A database it learnt from but held none of out is
    refused unless --all-labelled: the score would be its training score.
    """
    from app.classify.checkpoint import read_type_checkpoint
    from app.classify.classifier import TypeClassifier
    from app.classify.train import evaluate_classifier, format_confusion, select_tracks

    checkpoint = read_type_checkpoint(model)
    classifier = TypeClassifier.from_checkpoint(checkpoint, model)
    crops, labels = _labelled_crops(database, videos_dir, checkpoint.input_size, classifier.classes, checkpoint.margin)
    held = set(checkpoint.metadata.get("held_out_tracks", []))
    trained = set(checkpoint.metadata.get("trained_tracks", []))
    if not all_labelled:
        rows = [i for i, (v, t) in enumerate(crops.keys) if f"{v}:{t}" in held]
        seen = sum(f"{v}:{t}" in trained for v, t in crops.keys)
        if rows:
            crops, labels = select_tracks(crops, rows), [labels[i] for i in rows]
        elif seen:
            raise ConfigError(
                f"--model: {model} held out none of this database's labelled tracks and learnt from {seen} of them, "
                "so their score would be its training score (train with --held-out above 0 and more labels per "
                "class, or give --all-labelled to score them anyway)"
            )
    if not labels:
        raise ConfigError(f"--db: {database} has no labelled tracks of the classes {', '.join(classifier.classes)}")
    evaluation = evaluate_classifier(classifier, crops, labels)
    emit(as_json, evaluation.to_json(), format_confusion(evaluation))


@classify.command("apply")
@click.option("--db", "database", type=_FILE, required=True)
@click.option("--model", type=_FILE, required=True, help="Type classifier checkpoint (classify train --out).")
@_videos_option
@click.option(
    "--zones",
    "zones_dir",
    type=_FOLDER,
    default=Path("zones"),
    show_default=True,
    help="Camera files, to recompute the events with the new classes.",
)
@setting(
    "classifier.min_confidence",
    "--min-confidence",
    type=click.FloatRange(0, 1),
    help="Vote below which the stored class is kept (default: the job file's, else 0.7).",
)
@click.option("--camera", help="Only this camera's videos.")
@click.option("--job", "job_file", type=_PATH, help="Take analytics and classifier settings from this job file.")
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def classify_apply(
    database: Path,
    model: Path,
    videos_dir: Path | None,
    zones_dir: Path,
    camera: str | None,
    job_file: Path | None,
    as_json: bool,
) -> None:
    """Re-class every stored track by the classifier's vote over its crops, and recompute its video's events.

    No detection or tracking is rerun. A video whose file or camera file is missing is skipped unchanged.
    """
    from app.classify.classifier import TypeClassifier
    from app.job.reclassify import apply_classifier
    from app.values import VideoStatus

    config = job_config(job_file)
    classifier = TypeClassifier.load(model)
    results = apply_classifier(
        database, classifier, videos_dir, zones_dir, config.analytics, config.classifier.min_confidence, camera
    )
    lines = [f"{'video':<40} {'status':<8} {'changed':>7}  tracks per class after"]
    for r in results:
        after = ", ".join(f"{c} {n}" for c, n in sorted(r.classes_after.items()))
        reason = f"  ({r.error})" if r.error else ""
        lines.append(f"{r.video.path.name[:40]:<40} {r.status:<8} {r.changed:>7}  {after}{reason}")
    done = sum(r.status == VideoStatus.DONE for r in results)
    lines.append(f"{done} of {len(results)} video(s) re-classed")
    learnt_from = {video for video, _ in classifier.trained_tracks}
    taught = {r.video.camera_id for r in results if r.video.video_id in learnt_from}
    untaught = sorted({r.video.camera_id for r in results if r.status == VideoStatus.DONE} - taught)
    if classifier.trained_tracks and untaught:
        click.echo(
            f"note: the classifier learnt from no label of camera(s) {', '.join(untaught)}: its classes there are "
            "untested; review a few crossings of each (`traffic-job ui`) and see `report accuracy`",
            err=True,
        )
    payload = [
        {"video_id": r.video.video_id, "path": str(r.video.path), "status": r.status, "before": r.classes_before}
        | {"after": r.classes_after, "changed": r.changed, "reason": r.error}
        for r in results
    ]
    emit(as_json, payload, "\n".join(lines))
