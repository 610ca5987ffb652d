"""The demo detector: YOLOv5n + AIFI trained from scratch on frames of rendered synthetic clips.

Reproduce ``app/detect/weights/demo_yolov5n_aifi.pt`` (the exact command is in app/detect/weights/README.md)::

    .venv/bin/python -m app.train.make_demo_model --out app/detect/weights/demo_yolov5n_aifi.pt

Steps: render ``--clips`` training clips, one val clip and ``--test-clips`` held-out test clips
(:func:`app.train.synthetic.synthetic_dataset`, seeds ``--seed``, ``--seed + 1``, ...), train
(:func:`app.train.detector.train_detector`) from random weights (no third-party weights go into the file), copy
the best epoch's checkpoint to ``--out``, then score it on the test clips, which neither training nor the
choice of epoch saw, and print the scores as JSON (``--json`` also writes them to a file).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from app.config import DetectorConfig
from app.detect.checkpoint import read_weights, save_checkpoint
from app.detect.detector import load_detector
from app.evaluate.detection import evaluate_detector
from app.train.augment import AugmentConfig
from app.train.detector import Hyper, train_detector
from app.train.synthetic import synthetic_dataset

ARCHITECTURE = "yolov5n-aifi"
BN_MOMENTUM = 0.1
"""A run of a few hundred iterations needs faster BatchNorm statistics than YOLOv5's 0.03."""


def held_out_scores(weights: Path, data_yaml: Path, img_size: int, split: str = "test") -> dict:
    """AP50, AP50:95, P and R of a checkpoint on a split, YOLOv5-val style (confidence 0.001, NMS IoU 0.6)."""
    detector = load_detector(weights, DetectorConfig(conf_threshold=0.001, iou_threshold=0.6, img_size=img_size),
                             raw_classes=True)
    result = evaluate_detector(detector, data_yaml, split)
    return {"mean": result["mean"], "conf_threshold": result["conf_threshold"], "n_images": result["n_images"],
            "classes": {n: {k: c[k] for k in ("ap50", "ap50_95", "precision", "recall", "n_gt")}
                        for n, c in result["classes"].items()}}


def make_demo_model(out: Path, work: Path, clips: int, test_clips: int, seed: int, epochs: int, batch: int,
                    img_size: int, lr0: float, scale: float, duration_s: float, frame_step: int,
                    close_mosaic: int = 0, progress: bool = True) -> dict:
    """Build the dataset in ``work``, train, write the best epoch to ``out`` with the recipe and held-out scores
    in its metadata; returns the report (scores, timings)."""
    recipe = {"clips": clips, "test_clips": test_clips, "seed": seed, "epochs": epochs, "batch": batch,
              "img_size": img_size, "lr0": lr0, "scale": scale, "duration_s": duration_s, "frame_step": frame_step,
              "close_mosaic": close_mosaic}
    started, cpu_started = time.time(), time.process_time()
    data_yaml = synthetic_dataset(work / "data", n_clips=clips, seed=seed, val_clips=1, test_clips=test_clips,
                                  duration_s=duration_s, frame_step=frame_step)
    built = time.time()
    best = train_detector(
        data_yaml, ARCHITECTURE, None, epochs, batch, img_size, "cpu", work / "run", progress=progress,
        hyper=Hyper(optimizer="AdamW", lr0=lr0, warmup_epochs=1.0, bn_momentum=BN_MOMENTUM),
        augment=AugmentConfig(scale=scale), seed=seed, close_mosaic=close_mosaic,
    )
    trained = time.time()
    scores = held_out_scores(best, data_yaml, img_size)
    write_demo_checkpoint(best, out, recipe, scores)
    return {
        "weights": str(out), "size_bytes": out.stat().st_size, "architecture": ARCHITECTURE, "img_size": img_size,
        "test": scores, "recipe": recipe,
        "dataset_s": round(built - started, 1), "train_s": round(trained - built, 1),
        "cpu_s": round(time.process_time() - cpu_started, 1), "threads": torch.get_num_threads(),
    }


def write_demo_checkpoint(best: Path, out: Path, recipe: dict, scores: dict) -> None:
    """Copy a trained checkpoint to ``out``, its metadata naming the recipe and the held-out scores instead of
    the temporary dataset path."""
    checkpoint = read_weights(best)
    last_seed = recipe["seed"] + recipe["clips"] + recipe["test_clips"]
    metadata = {
        **checkpoint.metadata,
        "data": f"synthetic clips (app.train.synthetic), seeds {recipe['seed']}..{last_seed}: "
                f"{recipe['clips']} train, 1 val, {recipe['test_clips']} test",
        "recipe": "app.train.make_demo_model " + " ".join(f"{k}={v}" for k, v in recipe.items()),
        "test_ap50": round(scores["mean"]["ap50"], 5), "test_ap50_95": round(scores["mean"]["ap50_95"], 5),
    }
    save_checkpoint(replace(checkpoint, metadata=metadata), out)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("app/detect/weights/demo_yolov5n_aifi.pt"))
    parser.add_argument("--work", type=Path, default=None, help="folder for dataset and run (default: temporary)")
    parser.add_argument("--clips", type=int, default=16, help="training clips")
    parser.add_argument("--test-clips", type=int, default=2, help="held-out clips scored at the end")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--epochs", type=int, default=15)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--img-size", type=int, default=256)
    parser.add_argument("--lr0", type=float, default=2e-3)
    parser.add_argument("--scale", type=float, default=0.3, help="zoom range of the augmentation, 1 +- scale")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds per clip")
    parser.add_argument("--frame-step", type=int, default=5, help="keep every n-th frame")
    parser.add_argument("--close-mosaic", type=int, default=3, help="last epochs trained without mosaic")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (1: on a shared 2-core machine a second thread mostly spins)")
    parser.add_argument("--json", type=Path, default=None, help="also write the report here")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        report = make_demo_model(args.out, work, args.clips, args.test_clips, args.seed, args.epochs, args.batch,
                                 args.img_size, args.lr0, args.scale, args.duration, args.frame_step,
                                 args.close_mosaic, progress=not args.quiet)
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()
