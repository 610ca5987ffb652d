"""Ignored ground truth and distractors: predictions on them are neither true nor false positives."""

from __future__ import annotations

import pytest
from mot_builders import mot_rows as rows

from app.errors import InputFormatError
from app.evaluate.mot import evaluate_sequence

A, B = (0, 0, 10, 10), (50, 0, 60, 10)


def test_prediction_on_ignored_gt_is_removed() -> None:
    gt = rows([(1, 1, *A), (1, 2, *B)], score=[1, 0])  # gt 2 is 'do not consider'
    pred = rows([(1, 7, *A), (1, 8, *B)])
    m = evaluate_sequence(gt, pred)
    assert (m["CLR_TP"], m["CLR_FN"], m["CLR_FP"], m["MT"] + m["PT"] + m["ML"]) == (1, 0, 0, 1)
    assert m["IDFP"] == 0 and m["HOTA"] == pytest.approx(1.0)


def test_prediction_on_distractor_is_removed() -> None:
    gt = rows([(1, 1, *A)])
    pred = rows([(1, 7, *A), (1, 8, *B), (2, 8, *B)])
    distractor = rows([(1, -1, *B)])  # only in frame 1: the frame-2 prediction stays a false positive
    m = evaluate_sequence(gt, pred, distractors=distractor)
    assert (m["CLR_TP"], m["CLR_FP"]) == (1, 1)
    assert evaluate_sequence(gt, pred)["CLR_FP"] == 2


def test_prediction_on_real_object_beside_distractor_stays() -> None:
    # The distractor overlaps the real object; the one prediction fits the real object better, so the joint
    # assignment gives it to the object and it is scored as a true positive rather than removed.
    gt = rows([(1, 1, *A)])
    distractor = rows([(1, -1, 0, 0, 10, 7)])  # IoU 0.7 with the prediction
    m = evaluate_sequence(gt, rows([(1, 7, *A)]), distractors=distractor)
    assert (m["CLR_TP"], m["CLR_FP"], m["CLR_FN"]) == (1, 0, 0)


def test_duplicate_id_in_a_frame_is_an_error() -> None:
    gt = rows([(1, 1, *A)])
    with pytest.raises(InputFormatError, match="id 7 appears 2 times in frame 1"):
        evaluate_sequence(gt, rows([(1, 7, *A), (1, 7, *B)]))
