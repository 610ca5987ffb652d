"""Training from scratch works end to end: the loss falls and the detector finds held-out synthetic traffic
better than chance.

Four epochs over two short training clips at 256 px, one thread: about 105 s of CPU on a 2-core Xeon at 2.0 GHz
(the previous recipe, six epochs over three clips: 205 s); marked slow (CI runs it, `pytest -m "not slow"`
leaves it out). Seeded, so it scores the same every run on one machine: loss 0.195 -> 0.134, held-out AP50 0.19
(a detector that guesses boxes scores about 0). The four-class recipe of the demo model (16 minutes, AP50 0.96)
is measured by tests/benchmarks/detector_training.py."""

from __future__ import annotations

import csv

import pytest

from app.config import AugmentConfig, Hyper
from app.train.detector import train_detector
from app.train.make_demo_model import held_out_scores
from app.train.synthetic import synthetic_dataset

IMG_SIZE = 256
LOSSES = ("box_loss", "obj_loss", "cls_loss")


@pytest.mark.slow
def test_training_from_scratch_lowers_the_loss_and_beats_chance_on_a_held_out_clip(tmp_path):
    data_yaml = synthetic_dataset(
        tmp_path / "data",
        n_clips=4,
        seed=200,
        val_clips=1,
        test_clips=1,
        duration_s=12.0,
        frame_step=4,
        class_mix=(0.5, 0.5, 0.0, 0.0),
    )
    best = train_detector(
        data_yaml,
        "yolov5n-aifi",
        epochs=4,
        batch=8,
        img_size=IMG_SIZE,
        out_dir=tmp_path / "run",
        progress=False,
        hyper=Hyper(optimizer="AdamW", lr0=2e-3, warmup_epochs=1.0, bn_momentum=0.1),
        augment=AugmentConfig(scale=0.3),
        close_mosaic=2,
        seed=200,
    )
    with (tmp_path / "run" / "results.csv").open() as handle:
        epochs = list(csv.DictReader(handle))
    first, last = epochs[0], epochs[-1]
    assert len(epochs) == 4
    assert all(float(last[k]) < float(first[k]) for k in LOSSES), (first, last)
    assert sum(float(last[k]) for k in LOSSES) < 0.8 * sum(float(first[k]) for k in LOSSES)
    scores = held_out_scores(best, data_yaml, IMG_SIZE)  # the test clip: not trained on, not used to pick best
    assert scores["n_images"] == 30
    assert scores["classes"]["car"]["n_gt"] > 0 and scores["classes"]["bus"]["n_gt"] > 0
    assert scores["mean"]["ap50"] >= 0.1, scores
