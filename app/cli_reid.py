"""``traffic-job reid train|eval|export-onnx`` and ``traffic-job eval ablation``: the appearance side of the tracker.

Thin wrappers like the rest of the command line: they gather crops (MOT ground truth + video, VeRi-style folders,
or this project's own stored tracks), call :mod:`app.reid` or :mod:`app.evaluate.ablation`, and print the result
(``--json`` for machine-readable output). A user mistake is one line on stderr and exit code 2.

``app.cli`` registers them: ``main.add_command(reid)`` and ``eval_group.add_command(eval_ablation)``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from app.cli_common import check_output_file, emit, reports_errors
from app.errors import ConfigError, VideoError

if TYPE_CHECKING:
    from app.reid.dataset import CropSet
    from app.reid.embedder import OnnxEmbedder, TorchEmbedder

_PATH = click.Path(path_type=Path)
_FILE = click.Path(exists=True, dir_okay=False, path_type=Path)
_FOLDER = click.Path(exists=True, file_okay=False, path_type=Path)


def _mot_option(help_text: str) -> Callable[[Any], Any]:
    return click.option("--mot", "mot", type=(_FILE, _FILE), multiple=True, metavar="VIDEO GT", help=help_text)


def _db_crops(database: Path, min_points: int, min_conf: float, per_id: int | None) -> CropSet:
    """Crops of the confident, long tracks of every done video in ``database`` (source (c) of ``reid train``).

    Videos whose file is no longer at ``videos.path`` are skipped with a warning.
    """
    from app.reid.dataset import confident_tracks, crops_from_stored_tracks
    from app.store import queries, results
    from app.store.database import Database

    store = Database(database, read_only=True)
    store.check_schema()
    videos = []
    for row in store.run(queries.done_videos):
        path = Path(row["path"])
        if not path.is_file():
            click.echo(f"warning: {database}: video {row['video_id']} is no longer at {path}; skipped", err=True)
            continue
        points = store.run(results.read_track_points, row["video_id"])
        summary = store.run(results.read_track_summary, row["video_id"])
        videos.append((path, confident_tracks(points, summary, min_points, min_conf)))
    if not videos:
        raise ConfigError(f"--db: {database} has no processed video whose file is still there")
    return crops_from_stored_tracks(videos, per_id)


def _gather_crops(
    mot: tuple[tuple[Path, Path], ...],
    veri: tuple[Path, ...],
    database: Path | None,
    min_points: int,
    min_conf: float,
    per_id: int | None,
    min_visibility: float,
) -> CropSet:
    """One CropSet from every source given, identities kept apart per clip, folder and video."""
    from app.reid.dataset import CropSet, crops_from_sources

    if not (mot or veri or database):
        raise ConfigError("no crops to work on: give --mot VIDEO GT, --veri DIR or --db DB.duckdb")
    try:
        parts = [crops_from_sources(mot, veri, min_visibility, per_id)]
        if database is not None:
            parts.append(_db_crops(database, min_points, min_conf, per_id))
    except VideoError as exc:  # a bad input file is a usage error here, not one failed video of a batch
        raise ConfigError(str(exc)) from None
    crops = CropSet.concatenate([p for p in parts if len(p)])
    if len(crops.identities) < 2:
        raise ConfigError(
            f"the sources give {len(crops)} crops of {len(crops.identities)} identities; at least 2 identities are "
            "needed (check the files, or loosen --min-visibility / --min-points / --min-conf)"
        )
    return crops


def _crop_source_options(command):
    options = [
        _mot_option("MOTChallenge ground truth and its video (repeatable); one identity per gt id."),
        click.option("--veri", type=_FOLDER, multiple=True,
                     help="VeRi-style folder of <id>_c<camera>_*.jpg (repeatable)."),
        click.option("--db", "database", type=_FILE, help="A traffic-job DuckDB file: its long, confident tracks."),
        click.option("--min-points", type=click.IntRange(min=2), default=30, show_default=True,
                     help="--db: tracks with fewer points are left out."),
        click.option("--min-conf", type=click.FloatRange(0, 1), default=0.7, show_default=True,
                     help="--db: tracks of lower mean detection confidence are left out."),
        click.option("--min-visibility", type=click.FloatRange(0, 1), default=0.6, show_default=True,
                     help="--mot: gt rows less visible than this are left out."),
        click.option("--per-id", type=click.IntRange(min=1), default=50, show_default=True,
                     help="At most this many crops per identity, spread along its track."),
    ]  # fmt: skip
    for option in reversed(options):
        command = option(command)
    return command


@click.group()
def reid() -> None:
    """Train, evaluate and export the tracker's appearance embedders (paper section 4.3, Tables 2 and 3)."""


@reid.command("train")
@click.option("--out", required=True, type=_PATH, help="Embedder checkpoint to write (after every epoch).")
@click.option(
    "--arch",
    type=click.Choice(["resnet36", "cnn"]),
    default="resnet36",
    show_default=True,
    help="resnet36: the improved net of Table 3 (512-d); cnn: original DeepSORT, Table 2 (128-d).",
)
@click.option(
    "--width",
    type=click.IntRange(min=1),
    default=32,
    show_default=True,
    help="Channels of the first row (32 = the paper's tables; every row scales with it).",
)
@click.option("--epochs", type=click.IntRange(min=1), default=10, show_default=True)
@click.option("--batches-per-epoch", type=click.IntRange(min=1), help="PK batches per epoch (default: one pass).")
@click.option("--lr", type=click.FloatRange(min=0, min_open=True), default=1e-3, show_default=True)
@_crop_source_options
@click.option(
    "--held-out",
    type=click.FloatRange(0, 1, max_open=True),
    default=0.0,
    show_default=True,
    help="Share of identities kept out of training and scored (rank-1, mAP) after every epoch.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--device", default="cpu", show_default=True, help="cpu or cuda.")
@click.option("--json", "as_json", is_flag=True, help="Print the per-epoch history as JSON.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
@reports_errors
def reid_train(
    out: Path, arch: str, width: int, epochs: int, batches_per_epoch: int | None, lr: float,
    mot: tuple[tuple[Path, Path], ...], veri: tuple[Path, ...], database: Path | None, min_points: int,
    min_conf: float, min_visibility: float, per_id: int, held_out: float, seed: int, device: str, as_json: bool,
    quiet: bool,
) -> None:  # fmt: skip
    """Train an embedder on vehicle crops grouped by identity (cross-entropy + batch-hard triplet loss).

    Crops come from MOTChallenge ground truth with its video (--mot VIDEO GT), VeRi-style image folders (--veri)
    and the long, confident tracks this project stored in a DuckDB file (--db; each track one identity, crops
    cut from the video at videos.path). Sources combine; identities never merge across clips or videos.
    """
    from app.config import ReidTrainConfig
    from app.reid.dataset import query_gallery_split, split_identities
    from app.reid.train import train_reid

    check_output_file(out, "--out", create_dirs=True)  # before the crops are cut and the epochs run

    crops = _gather_crops(mot, veri, database, min_points, min_conf, per_id, min_visibility)
    validation = None
    train = crops
    if held_out > 0:
        try:
            train, kept_out = split_identities(crops, held_out, seed=seed)
        except ValueError as exc:
            raise ConfigError(f"--held-out {held_out}: {exc}") from None
        validation = query_gallery_split(kept_out, queries_per_id=2, seed=seed)
    if len(train.identities) < 2:
        raise ConfigError(f"--held-out {held_out} leaves {len(train.identities)} training identity; need 2")
    config = ReidTrainConfig(
        arch=arch, width=width, epochs=epochs, batches_per_epoch=batches_per_epoch, lr=lr, seed=seed,
        device=device, progress=not quiet,
    )  # fmt: skip
    sources = [f"mot {v.name}" for v, _ in mot] + [f"veri {d.name}" for d in veri]
    sources += [f"db {database.name}"] if database else []
    result = train_reid(train, config, out, validation, data="; ".join(sources))
    last = result.history[-1]
    scores = f", held-out rank-1 {last['rank1']:.3f} mAP {last['mAP']:.3f}" if "rank1" in last else ""
    text = (
        f"wrote {out} ({arch} width {width}; {len(train)} crops of {len(train.identities)} identities; "
        f"epoch {last['epoch']}: ce {last['ce']:.3f} triplet {last['triplet']:.3f}{scores})"
    )
    payload = {"checkpoint": str(out), "arch": arch, "width": width, "train_crops": len(train),
               "train_identities": int(len(train.identities)), "history": result.history}  # fmt: skip
    emit(as_json, payload, text)


def _parse_reid(kind: str, weights: Path | None) -> TorchEmbedder | OnnxEmbedder:
    """The embedder ``--reid`` names, or a one-line usage error."""
    from app.reid.embedder import load_embedder

    if kind in ("resnet36", "cnn"):
        if weights is None:
            raise ConfigError(f"--reid {kind} needs --weights W (an embedder checkpoint)")
    elif not kind.startswith("onnx:") or kind == "onnx:":
        raise ConfigError(f"--reid: {kind!r} is not resnet36, cnn or onnx:PATH")
    elif weights is not None:
        raise ConfigError(f"--weights: {kind} carries its own weights; --weights is for --reid resnet36 or cnn")
    embedder = load_embedder(kind, weights)
    assert embedder is not None, "only tracker.reid = none loads no embedder"
    return embedder


@reid.command("eval")
@click.option("--reid", "kind", required=True, help="resnet36, cnn (with --weights) or onnx:PATH.")
@click.option("--weights", type=_PATH, help="Embedder checkpoint for --reid resnet36|cnn.")
@_crop_source_options
@click.option("--queries-per-id", type=click.IntRange(min=1), default=2, show_default=True)
@click.option(
    "--min-frame-gap",
    type=click.IntRange(min=1),
    default=10,
    show_default=True,
    help="Gallery crops of a query's own track within this many frames of it are ignored.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the query draw.")
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def reid_eval(
    kind: str, weights: Path | None, mot: tuple[tuple[Path, Path], ...], veri: tuple[Path, ...],
    database: Path | None, min_points: int, min_conf: float, min_visibility: float, per_id: int,
    queries_per_id: int, min_frame_gap: int, seed: int, as_json: bool,
) -> None:  # fmt: skip
    """Rank-1, rank-5 and mAP of an embedder: per identity, random crops are queries, the rest the gallery.

    Sources as for `reid train` (--mot VIDEO GT, --veri DIR, --db DB.duckdb). For still images (VeRi) the
    same-camera crops of a query's identity are ignored, as in the VeRi protocol.
    """
    from app.reid.dataset import query_gallery_split
    from app.reid.evaluate import evaluate_reid

    embedder = _parse_reid(kind, weights)
    crops = _gather_crops(mot, veri, database, min_points, min_conf, per_id, min_visibility)
    query, gallery = query_gallery_split(crops, queries_per_id, seed=seed)
    scores = evaluate_reid(embedder, query, gallery, min_frame_gap)
    payload = {"reid": kind, "weights": str(weights) if weights else None, "identities": int(len(crops.identities)),
               "gallery": len(gallery), **scores}  # fmt: skip
    text = (
        f"{kind}: rank-1 {scores['rank1']:.3f}  rank-5 {scores['rank5']:.3f}  mAP {scores['mAP']:.3f}  "
        f"({scores['queries']} queries, {len(gallery)} gallery crops, {len(crops.identities)} identities)"
    )
    emit(as_json, payload, text)


@reid.command("export-onnx")
@click.argument("weights", type=_PATH)
@click.option("--out", required=True, type=_PATH, help="ONNX file to write.")
@reports_errors
def reid_export_onnx(weights: Path, out: Path) -> None:
    """Export embedder checkpoint WEIGHTS to ONNX (dynamic batch), usable as `--reid onnx:OUT`."""
    from app.reid.checkpoint import read_checkpoint
    from app.reid.onnx_export import export_onnx

    meta = read_checkpoint(weights)  # one-line WeightsError for a missing or foreign file
    check_output_file(out, "--out", create_dirs=True)
    try:
        export_onnx(weights, out)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"ONNX export needs the '{exc.name}' package: pip install 'traffic-job[onnx]'") from None
    h, w = meta.input_hw
    click.echo(f"wrote {out} ({meta.arch}, {meta.dim}-d, input {h}x{w})")


@click.command("ablation")
@click.option(
    "--duration",
    type=click.FloatRange(min=1),
    default=60.0,
    show_default=True,
    help="Length of the synthetic clip in seconds.",
)
@click.option("--seed", type=int, default=None, help="Scene seed (default: one the demo embedders never saw).")
@_mot_option("Also run on this MOTChallenge ground truth and its video (repeatable); detections are the gt plus noise.")
@click.option("--no-synthetic", is_flag=True, help="Only the --mot sequences.")
@click.option("--work", type=_PATH, help="Folder for the rendered clip (default: a temporary one).")
@click.option("--json", "as_json", is_flag=True)
@click.option("--quiet", is_flag=True, help="No progress bars.")
@reports_errors
def eval_ablation(
    duration: float, seed: int | None, mot: tuple[tuple[Path, Path], ...], no_synthetic: bool, work: Path | None,
    as_json: bool, quiet: bool,
) -> None:  # fmt: skip
    """The tracker ablation in the shape of the paper's Table 8: Kalman state {xyah, xywh} x appearance
    {none, cnn, resnet36} (the bundled demo embedders), MOTA MOTP IDF1 HOTA IDSW Frag per combination.

    Runs on a freshly rendered synthetic clip with occlusions (detections: ground truth with 10 % dropped and
    2 px jitter) and on each --mot sequence. Each video is decoded once; every combination tracks the same
    detections, and each embedder embeds each detection once.
    """
    from app.evaluate.ablation import ABLATION_SEED, format_ablation, run_ablation

    if no_synthetic and not mot:
        raise ConfigError("--no-synthetic needs at least one --mot VIDEO GT")
    result = run_ablation(
        duration_s=None if no_synthetic else duration, seed=ABLATION_SEED if seed is None else seed, mot=list(mot),
        work_dir=work, progress=not quiet,
    )  # fmt: skip
    emit(as_json, result.to_dict(), format_ablation(result))
