"""Detection AP against hand-computed cases (COCO matching, 101-point interpolation)."""

from __future__ import annotations

import numpy as np
import pytest

from app.evaluate.detection import (
    GroundTruthBoxes,
    average_precision,
    evaluate_detections,
    match_image,
    plot_pr_curves,
)
from app.values import Detections

NAMES = ("car", "bus")


def dets(rows) -> Detections:
    """rows of (x1, y1, x2, y2, conf, cls)."""
    a = np.asarray(rows, np.float64).reshape(-1, 6)
    return Detections.from_arrays(a[:, :4], a[:, 4], a[:, 5])


def truth(rows) -> GroundTruthBoxes:
    a = np.asarray(rows, np.float64).reshape(-1, 5)
    return GroundTruthBoxes.from_arrays(a[:, :4], a[:, 4])


def test_tp_fp_tp_sequence_gives_hand_computed_ap():
    # precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1: the envelope is 1 up to recall 0.5 (51 of the 101 points)
    # and 2/3 above it (50 points).
    gt = [truth([[0, 0, 10, 10, 0], [20, 0, 30, 10, 0]])]
    pred = [dets([[0, 0, 10, 10, 0.9, 0], [50, 50, 60, 60, 0.8, 0], [20, 0, 30, 10, 0.7, 0]])]
    result = evaluate_detections(pred, gt, NAMES)
    expected = (51 * 1.0 + 50 * 2 / 3) / 101
    car = result["classes"]["car"]
    assert car["ap50"] == pytest.approx(expected)
    assert car["ap50_95"] == pytest.approx(expected)  # exact boxes: the same at every threshold
    assert car["n_gt"] == 2 and car["n_pred"] == 3
    # best F1 (0.8) is at confidence 0.7, keeping all three predictions
    assert car["precision"] == pytest.approx(2 / 3) and car["recall"] == pytest.approx(1.0)
    assert 0.69 <= result["conf_threshold"] <= 0.7
    # bus has no ground truth: undefined, and left out of the mean
    assert result["classes"]["bus"]["ap50"] is None
    assert result["mean"]["ap50"] == pytest.approx(expected)


def test_precision_recall_at_a_given_confidence():
    gt = [truth([[0, 0, 10, 10, 0], [20, 0, 30, 10, 0]])]
    pred = [dets([[0, 0, 10, 10, 0.9, 0], [50, 50, 60, 60, 0.8, 0], [20, 0, 30, 10, 0.7, 0]])]
    car = evaluate_detections(pred, gt, NAMES, conf_threshold=0.75)["classes"]["car"]
    assert car["precision"] == pytest.approx(0.5) and car["recall"] == pytest.approx(0.5)
    none_kept = evaluate_detections(pred, gt, NAMES, conf_threshold=0.95)["classes"]["car"]
    assert none_kept["precision"] == 0.0 and none_kept["recall"] == 0.0


def test_iou_072_counts_at_five_of_ten_thresholds():
    # IoU 0.72 passes 0.50, 0.55, 0.60, 0.65, 0.70 and fails 0.75 .. 0.95: AP 1 at five, 0 at five.
    gt = [truth([[0, 0, 10, 10, 1]])]
    pred = [dets([[0, 0, 10, 7.2, 0.6, 1]])]
    bus = evaluate_detections(pred, gt, NAMES)["classes"]["bus"]
    assert bus["ap50"] == pytest.approx(1.0)
    assert bus["ap50_95"] == pytest.approx(0.5)


def test_duplicate_and_wrong_class_are_false_positives():
    gt = [truth([[0, 0, 10, 10, 0], [40, 0, 50, 10, 1]])]
    pred = [
        dets(
            [
                [0, 0, 10, 10, 0.9, 0],  # car TP
                [0, 0, 10, 10, 0.8, 0],  # duplicate: FP
                [40, 0, 50, 10, 0.95, 0],  # right place, wrong class: car FP; the bus stays unfound
            ]
        )
    ]
    tp = match_image(pred[0], gt[0])
    assert tp[:, 0].tolist() == [True, False, False]
    result = evaluate_detections(pred, gt, NAMES)
    # car: sorted FP(0.95), TP(0.9), FP(0.8): precision 0, 1/2, 1/3 at recall 0, 1, 1 -> envelope 1/2 everywhere
    assert result["classes"]["car"]["ap50"] == pytest.approx(0.5)
    assert result["classes"]["bus"]["ap50"] == 0.0 and result["classes"]["bus"]["recall"] == 0.0
    assert result["mean"]["ap50"] == pytest.approx(0.25)


def test_greedy_matching_takes_the_best_overlap_first():
    # one prediction overlapping two ground-truth boxes takes the one it overlaps most
    gt = [truth([[0, 0, 10, 10, 0], [2, 0, 12, 10, 0]])]
    pred = [dets([[2, 0, 12, 10, 0.9, 0], [0, 0, 10, 10, 0.8, 0]])]
    tp = match_image(pred[0], gt[0])
    assert tp[:, 0].tolist() == [True, True]
    assert tp.all()


def test_several_images_pool_their_predictions_by_confidence():
    gt = [truth([[0, 0, 10, 10, 0]]), truth([[0, 0, 10, 10, 0]])]
    pred = [dets([[0, 0, 10, 10, 0.5, 0]]), dets([[30, 30, 40, 40, 0.9, 0]])]
    # pooled: FP(0.9) then TP(0.5): precision 0, 1/2 at recall 0, 1/2 -> 1/2 for the 51 points up to 0.5
    car = evaluate_detections(pred, gt, NAMES)["classes"]["car"]
    assert car["ap50"] == pytest.approx(0.5 * 51 / 101)


def test_no_predictions_and_no_images():
    gt = [truth([[0, 0, 10, 10, 0]])]
    result = evaluate_detections([Detections.empty()], gt, NAMES)
    assert result["classes"]["car"]["ap50"] == 0.0
    empty = evaluate_detections([], [], NAMES)
    assert empty["mean"]["ap50"] == 0.0 and empty["n_images"] == 0
    with pytest.raises(ValueError):
        evaluate_detections([Detections.empty()], [], NAMES)


def test_average_precision_interpolates_at_101_recall_points():
    ap, sampled = average_precision(np.array([0.25, 0.5, 0.75, 1.0]), np.array([1.0, 0.5, 0.6, 0.4]))
    # envelope 1, 0.6, 0.6, 0.4 on recall (0, .25], (.25, .75], (.75, 1]
    expected = (26 * 1.0 + 50 * 0.6 + 25 * 0.4) / 101
    assert ap == pytest.approx(expected)
    assert sampled.shape == (101,)


def test_plot_pr_curves_writes_a_png_per_class(tmp_path):
    gt = [truth([[0, 0, 10, 10, 0], [40, 0, 50, 10, 1]])]
    pred = [dets([[0, 0, 10, 10, 0.9, 0], [40, 0, 50, 10, 0.8, 1]])]
    written = plot_pr_curves(evaluate_detections(pred, gt, NAMES), tmp_path)
    assert sorted(p.name for p in written) == ["pr_bus.png", "pr_car.png", "pr_curves.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)
