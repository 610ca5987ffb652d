"""The committed demo checkpoint loads, is small, and finds the vehicles of a synthetic clip it never saw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.common.motfile import read_mot
from app.config import DetectorConfig
from app.detect.detector import load_detector
from app.detect.weights_file import read_weights
from app.evaluate.detection import GroundTruthBoxes, evaluate_detections
from app.video.reader import read_frames
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

DEMO = Path(__file__).resolve().parents[2] / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"


def test_demo_weights_are_ours_and_small():
    assert DEMO.stat().st_size < 10_000_000
    checkpoint = read_weights(DEMO)
    assert checkpoint.architecture == "yolov5n-aifi" and checkpoint.img_size == 256
    assert checkpoint.class_names == ("car", "bus", "truck", "van")
    assert checkpoint.metadata["trained_from"] == "scratch" and checkpoint.metadata["test_ap50"] >= 0.9


def test_demo_weights_detect_an_unseen_clip(tmp_path):
    files = render_scene(SceneSpec(duration_s=3.0, seed=4242), tmp_path)  # not a training seed (0-18)
    detector = load_detector(DEMO, DetectorConfig(img_size=256, conf_threshold=0.001, iou_threshold=0.6))
    gt = read_mot(files.gt)
    frames = [f for f in read_frames(files.video) if f.index % 3 == 0]
    found = detector.detect([f.image for f in frames])
    truth = []
    for frame in frames:
        rows = gt.select((gt.frame == frame.index + 1) & (gt.visibility >= 0.3) & (gt.xywh[:, 2:] >= 8).all(1))
        truth.append(GroundTruthBoxes.from_arrays(rows.xyxy, rows.cls))
    result = evaluate_detections(found, truth, detector.class_names)
    assert sum(len(t.cls) for t in truth) > 30
    assert result["mean"]["ap50"] >= 0.8, result["mean"]
    # at the paper's confidence 0.5 most vehicles are found and few boxes are wrong
    at_half = evaluate_detections(found, truth, detector.class_names, conf_threshold=0.5)
    assert at_half["mean"]["recall"] >= 0.7 and at_half["mean"]["precision"] >= 0.7, at_half["mean"]
    assert all(np.all(d.conf >= 0.001) for d in found)


def test_detector_letterboxes_at_the_weights_own_size_unless_told():
    assert load_detector(DEMO, DetectorConfig()).config.img_size == 256
    assert load_detector(DEMO, DetectorConfig(img_size=320)).config.img_size == 320
