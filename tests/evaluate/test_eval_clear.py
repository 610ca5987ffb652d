"""CLEAR-MOT on sequences small enough to count by hand."""

from __future__ import annotations

import pytest
from mot_builders import mot_rows as rows

from app.evaluate.mot import evaluate_sequence

BOX = (0, 0, 10, 10)
FAR = (100, 100, 110, 110)


def test_perfect_tracker() -> None:
    gt = rows([(f, i, 20 * i, 0, 20 * i + 10, 10) for f in range(1, 6) for i in (1, 2)])
    m = evaluate_sequence(gt, gt)
    assert (m["MOTA"], m["MOTP"], m["CLR_TP"], m["CLR_FN"], m["CLR_FP"]) == (1.0, 1.0, 10, 0, 0)
    assert (m["IDSW"], m["Frag"], m["MT"], m["PT"], m["ML"]) == (0, 0, 2, 0, 0)


def test_one_id_switch() -> None:
    gt = rows([(f, 1, *BOX) for f in range(1, 5)])
    pred = rows([(f, 7 if f <= 2 else 8, *BOX) for f in range(1, 5)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["IDSW"], m["Frag"]) == (4, 1, 0)
    assert m["MOTA"] == pytest.approx((4 - 0 - 1) / 4)


def test_one_fragmentation() -> None:
    # Tracked in frames 1-2 and 4-5; in frame 3 the same track is elsewhere (a miss and a false positive).
    gt = rows([(f, 1, *BOX) for f in range(1, 6)])
    pred = rows([(f, 7, *(FAR if f == 3 else BOX)) for f in range(1, 6)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["CLR_FN"], m["CLR_FP"], m["IDSW"], m["Frag"]) == (4, 1, 1, 0, 1)
    assert m["MOTA"] == pytest.approx((4 - 1) / 5)
    # Tracked 4 of 5 frames = 80 %, which is not *more* than 80 %: partially tracked.
    assert (m["MT"], m["PT"], m["ML"]) == (0, 1, 0)


def test_frame_without_predictions_keeps_continuity() -> None:
    # TrackEval compatibility: a frame with no prediction at all does not end a tracked stretch.
    gt = rows([(f, 1, *BOX) for f in range(1, 6)])
    pred = rows([(f, 7, *BOX) for f in (1, 2, 4, 5)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["CLR_FN"], m["Frag"]) == (4, 1, 0)


def test_previous_match_kept_over_better_iou() -> None:
    # Track 7 follows the object at IoU 0.7; in frame 4 track 8 appears at IoU 0.9. A plain per-frame
    # Hungarian would switch to 8; CLEAR keeps the still-valid association.
    gt = rows([(f, 1, 0, 0, 10, 10) for f in range(1, 5)])
    pred = rows([(f, 7, 0, 0, 10, 7) for f in range(1, 5)] + [(4, 8, 0, 0, 10, 9)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["CLR_FP"], m["IDSW"]) == (4, 1, 0)
    assert m["MOTP"] == pytest.approx(0.7)


def test_all_false_positives() -> None:
    gt = rows([(f, 1, *BOX) for f in range(1, 4)])
    pred = rows([(f, 7, *FAR) for f in range(1, 4)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["CLR_FN"], m["CLR_FP"], m["ML"]) == (0, 3, 3, 1)
    assert m["MOTA"] == pytest.approx(-1.0)
    assert m["MOTP"] == 0.0


def test_threshold_is_inclusive() -> None:
    gt = rows([(1, 1, 0, 0, 10, 10)])
    half = rows([(1, 7, 0, 0, 10, 5)])  # IoU exactly 0.5
    assert evaluate_sequence(gt, half)["CLR_TP"] == 1
    assert evaluate_sequence(gt, half, iou_threshold=0.6)["CLR_TP"] == 0
