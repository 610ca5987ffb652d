"""The demo detector: YOLOv5n + AIFI trained from scratch on frames of rendered synthetic clips.

Reproduce ``app/detect/weights/demo_yolov5n_aifi.pt`` (the exact command is in app/detect/weights/README.md)::

    .venv/bin/python -m app.train.make_demo_model --out app/detect/weights/demo_yolov5n_aifi.pt

Steps: render the training clips, one val clip and the held-out test clips
(:func:`app.train.synthetic.synthetic_dataset`, seeds ``seed``, ``seed + 1``, ... in that order), train
(:func:`app.train.detector.train_detector`) from random weights, so no third-party weights go into the file,
score the best epoch on the test clips (which neither training nor the choice of epoch saw), write it to
``--out`` with the recipe and those scores in its metadata, and print a JSON report (``--json``: also to a file).
Every option defaults to :class:`DemoRecipe`, the recipe of the committed file. One torch thread by default: on
the shared 2-core machine a second thread mostly spins.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import torch

from app.config import AugmentConfig, DetectorConfig, Hyper
from app.detect.checkpoint import save_checkpoint
from app.detect.detector import load_detector
from app.detect.weights_file import read_weights
from app.train.detector import train_detector
from app.train.synthetic import synthetic_dataset
from app.train.validate import evaluate_detector

ARCHITECTURE = "yolov5n-aifi"
BN_MOMENTUM = 0.1
"""A run of a few hundred iterations needs faster BatchNorm statistics than YOLOv5's 0.03."""


@dataclass(frozen=True)
class DemoRecipe:
    """Everything that decides the demo weights. clips / test_clips: training and held-out clips (one val clip
    besides); duration_s, frame_step: seconds per clip and every n-th frame kept; scale: zoom range of the
    augmentation (1 +- scale); close_mosaic: last epochs without mosaic; the rest as in train_detector."""

    clips: int = 16
    test_clips: int = 2
    seed: int = 0
    epochs: int = 15
    batch: int = 8
    img_size: int = 256
    lr0: float = 2e-3
    scale: float = 0.3
    duration_s: float = 20.0
    frame_step: int = 5
    close_mosaic: int = 3


def held_out_scores(weights: Path, data_yaml: Path, img_size: int, split: str = "test") -> dict:
    """AP50, AP50:95, P and R of a checkpoint on a split, YOLOv5-val style (confidence 0.001, NMS IoU 0.6)."""
    detector = load_detector(
        weights, DetectorConfig(conf_threshold=0.001, iou_threshold=0.6, img_size=img_size), raw_classes=True
    )
    result = evaluate_detector(detector, data_yaml, split)
    return {
        "mean": result["mean"],
        "conf_threshold": result["conf_threshold"],
        "n_images": result["n_images"],
        "classes": {
            n: {k: c[k] for k in ("ap50", "ap50_95", "precision", "recall", "n_gt")}
            for n, c in result["classes"].items()
        },
    }


def make_demo_model(out: Path, work: Path, recipe: DemoRecipe = DemoRecipe(), progress: bool = True) -> dict:
    """Build the dataset in ``work``, train, write the best epoch to ``out`` with the recipe and held-out scores
    in its metadata; returns the report (scores, timings)."""
    r = recipe
    started, cpu_started = time.time(), time.process_time()
    data_yaml = synthetic_dataset(
        work / "data",
        n_clips=r.clips,
        seed=r.seed,
        val_clips=1,
        test_clips=r.test_clips,
        duration_s=r.duration_s,
        frame_step=r.frame_step,
    )
    built = time.time()
    best = train_detector(
        data_yaml,
        ARCHITECTURE,
        None,
        r.epochs,
        r.batch,
        r.img_size,
        "cpu",
        work / "run",
        progress=progress,
        hyper=Hyper(optimizer="AdamW", lr0=r.lr0, warmup_epochs=1.0, bn_momentum=BN_MOMENTUM),
        augment=AugmentConfig(scale=r.scale),
        seed=r.seed,
        close_mosaic=r.close_mosaic,
    )
    trained = time.time()
    scores = held_out_scores(best, data_yaml, r.img_size)
    write_demo_checkpoint(best, out, recipe, scores)
    return {
        "weights": str(out),
        "size_bytes": out.stat().st_size,
        "architecture": ARCHITECTURE,
        "img_size": r.img_size,
        "test": scores,
        "recipe": asdict(recipe),
        "dataset_s": round(built - started, 1),
        "train_s": round(trained - built, 1),
        "cpu_s": round(time.process_time() - cpu_started, 1),
        "threads": torch.get_num_threads(),
    }


def write_demo_checkpoint(best: Path, out: Path, recipe: DemoRecipe, scores: dict) -> None:
    """Copy a trained checkpoint to ``out``, its metadata naming the recipe and the held-out scores instead of
    the temporary dataset path."""
    checkpoint = read_weights(best)
    last_seed = recipe.seed + recipe.clips + recipe.test_clips
    metadata = {
        **checkpoint.metadata,
        "data": f"synthetic clips (app.train.synthetic), seeds {recipe.seed}..{last_seed}: "
        f"{recipe.clips} train, 1 val, {recipe.test_clips} test",
        "recipe": "app.train.make_demo_model " + " ".join(f"{k}={v}" for k, v in asdict(recipe).items()),
        "test_ap50": round(scores["mean"]["ap50"], 5),
        "test_ap50_95": round(scores["mean"]["ap50_95"], 5),
    }
    save_checkpoint(replace(checkpoint, metadata=metadata), out)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("app/detect/weights/demo_yolov5n_aifi.pt"))
    parser.add_argument("--work", type=Path, default=None, help="folder for dataset and run (default: temporary)")
    for f in fields(DemoRecipe):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (1: on a shared 2-core machine a second thread mostly spins)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the report here")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    recipe = DemoRecipe(**{f.name: getattr(args, f.name) for f in fields(DemoRecipe)})
    with tempfile.TemporaryDirectory() as tmp:
        report = make_demo_model(args.out, args.work or Path(tmp), recipe, progress=not args.quiet)
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()
