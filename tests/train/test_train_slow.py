"""Training from scratch works end to end: a small detector learns synthetic traffic to AP50 >= 0.9 on held-out clips.

About 5 minutes (300 s wall, 285 s CPU, one thread, on the shared 2-core development machine), so marked slow;
seeded, so it scores the same every run (held-out AP50 0.995). Cars and buses only, so that 480 iterations
suffice; the four-class recipe of the demo model (16 minutes) is measured by tests/benchmarks/detector_training.py.
"""

from __future__ import annotations

import time

import pytest

from app.train.augment import AugmentConfig
from app.train.detector import Hyper, train_detector
from app.train.make_demo_model import held_out_scores
from app.train.synthetic import synthetic_dataset

IMG_SIZE = 256


@pytest.mark.slow
def test_training_from_scratch_reaches_ap50_090_on_held_out_clips(tmp_path):
    started = time.time()
    data_yaml = synthetic_dataset(tmp_path / "data", n_clips=8, seed=200, val_clips=1, test_clips=1,
                                  duration_s=12.0, frame_step=4, class_mix=(0.5, 0.5, 0.0, 0.0))
    best = train_detector(
        data_yaml, "yolov5n-aifi", epochs=16, batch=8, img_size=IMG_SIZE, out_dir=tmp_path / "run", progress=False,
        hyper=Hyper(optimizer="AdamW", lr0=2e-3, warmup_epochs=1.0, bn_momentum=0.1),
        augment=AugmentConfig(scale=0.3), close_mosaic=2, seed=200,
    )
    scores = held_out_scores(best, data_yaml, IMG_SIZE)  # the test clip: not trained on, not used to pick best
    elapsed = time.time() - started
    print(f"slow training test: {elapsed:.0f} s, held-out {scores['mean']}")
    assert scores["n_images"] == 30
    assert scores["classes"]["car"]["n_gt"] > 0 and scores["classes"]["bus"]["n_gt"] > 0
    assert scores["mean"]["ap50"] >= 0.9, scores
