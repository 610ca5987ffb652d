"""The tracker on a real KITTI sequence (PointRCNN cars, motion only), scored by app.evaluate."""

from __future__ import annotations

import numpy as np
import pytest

from app.config import AssociationConfig, TrackerConfig
from app.evaluate.kitti import read_kitti_labels, read_pointrcnn_detections
from app.evaluate.mot import evaluate_sequence
from app.track.mot_tracking import detections_per_frame, points_to_rows, run_tracker


@pytest.mark.parametrize("kf", ["xywh", "xyah"])
def test_kitti_0003_is_tracked_well(shared_data, kf):
    root = shared_data / "kitti-tracking"
    gt, distractors = read_kitti_labels(root / "label_02" / "0003.txt")
    dets = read_pointrcnn_detections(root / "det_pointrcnn_car" / "0003.txt")
    n_frames = int(max(gt.frame.max(), dets.frame.max()))
    config = TrackerConfig(
        kf=kf, association=AssociationConfig(min_conf=float(1 / (1 + np.exp(-1.0))))
    )  # logit 1, as the benchmark
    points, summary, seconds = run_tracker(config, detections_per_frame(dets, n_frames), fps=10.0)
    metrics = evaluate_sequence(gt, points_to_rows(points), distractors=distractors)
    # benchmark figures: MOTA 84.8 / 81.8, IDF1 92.2 / 87.6, IDSW 0 / 1 (xywh / xyah); margins for drift
    assert metrics["MOTA"] > 0.78 and metrics["IDF1"] > 0.82 and metrics["IDSW"] <= 4
    assert len(summary) < 3 * len(np.unique(gt.ids))
