"""KITTI label_02 and PointRCNN readers on the shared files, and on tiny hand-written ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.common.motfile import MotRows
from app.errors import InputFormatError
from app.evaluate.kitti import read_kitti_labels, read_pointrcnn_detections
from app.evaluate.mot import evaluate_sequence


@pytest.fixture(scope="module")
def kitti(shared_data: Path) -> Path:
    return shared_data / "kitti-tracking"


def test_labels_counts_and_frame_base(kitti: Path) -> None:
    gt, distractors = read_kitti_labels(kitti / "label_02" / "0000.txt")
    # 0000.txt: 243 Car, 292 Van, 378 DontCare lines; frames 0..153 in the file.
    assert len(gt) == 243 and len(distractors) == 292 + 378
    assert distractors.frame.min() == 1 and max(gt.frame.max(), distractors.frame.max()) == 154
    assert np.all(gt.score == 1) and np.all(gt.ids >= 0) and np.all(gt.cls == -1)
    # First line: "0 -1 DontCare ... 219.31 188.49 245.50 218.56 ..."
    first = np.flatnonzero((distractors.frame == 1) & (distractors.ids == -1))[0]
    np.testing.assert_allclose(distractors.xyxy[first], [219.31, 188.49, 245.50, 218.56])
    assert len(np.unique(gt.ids)) == 9


def test_detections_counts_and_frame_base(kitti: Path) -> None:
    det = read_pointrcnn_detections(kitti / "det_pointrcnn_car" / "0000.txt")
    assert len(det) == 1054 and det.frame.min() == 1 and det.frame.max() == 154
    assert np.all(det.ids == -1)
    # First line: "0,2,298.3125,165.1800,458.2292,293.4391,8.2981,..."
    np.testing.assert_allclose(det.xyxy[0], [298.3125, 165.18, 458.2292, 293.4391])
    assert det.score[0] == pytest.approx(1 / (1 + np.exp(-8.2981)))
    raw = read_pointrcnn_detections(kitti / "det_pointrcnn_car" / "0000.txt", as_probability=False)
    assert raw.score[0] == pytest.approx(8.2981)
    assert np.all((det.score > 0) & (det.score < 1))


def test_ground_truth_as_tracker_scores_perfectly_with_distractors(kitti: Path) -> None:
    gt, distractors = read_kitti_labels(kitti / "label_02" / "0020.txt")
    m = evaluate_sequence(gt, gt, distractors=distractors)
    assert (m["MOTA"], m["IDF1"], m["HOTA"]) == pytest.approx((1.0, 1.0, 1.0))


def test_van_and_dontcare_are_distractors(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    tail = " 1.5 1.6 3.9 1.0 1.0 10.0 0.1"
    path.write_text(
        "0 3 Car 0 0 -1.5 10 20 110 80" + tail + "\n"
        "0 4 Van 0 0 -1.5 200 20 300 80" + tail + "\n"
        "0 -1 DontCare -1 -1 -10 400 20 500 80 -1000 -1000 -1000 -10 -1 -1 -1\n"
        "1 5 Pedestrian 0 0 -1.5 600 20 620 80" + tail + "\n"
    )
    gt, distractors = read_kitti_labels(path)
    assert gt.frame.tolist() == [1] and gt.ids.tolist() == [3]
    np.testing.assert_allclose(gt.xywh, [[10, 20, 100, 60]])
    assert distractors.ids.tolist() == [4, -1]
    # A tracker box on the Van and one on the DontCare region are removed, not false positives.
    d = distractors
    tracks = MotRows(d.frame, np.array([8, 9]), d.xywh, np.ones(2), d.cls, d.visibility)
    m = evaluate_sequence(gt, tracks, distractors=distractors)
    assert (m["CLR_FP"], m["CLR_FN"]) == (0, 1)


def test_malformed_label_line_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.txt"
    path.write_text("0 3 Car 0 0 -1.5 10 20 110\n")
    with pytest.raises(InputFormatError, match="bad.txt:1"):
        read_kitti_labels(path)
    path.write_text("0,2,1,2,x,4,0.5\n")
    with pytest.raises(InputFormatError, match="not a number"):
        read_pointrcnn_detections(path)
