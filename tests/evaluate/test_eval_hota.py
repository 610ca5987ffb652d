"""HOTA by hand: the alpha sweep, association accuracy and the alignment-aware matching."""

from __future__ import annotations

import numpy as np
import pytest
from mot_builders import mot_rows as rows

from app.evaluate.hota import ALPHA_05, ALPHAS, HotaCounts
from app.evaluate.mot import evaluate_sequence, score_sequence

BOX = (0, 0, 10, 10)


def test_alphas() -> None:
    np.testing.assert_allclose(ALPHAS, np.linspace(0.05, 0.95, 19))
    assert ALPHAS[ALPHA_05] == pytest.approx(0.5)


def test_perfect_tracker_hota() -> None:
    gt = rows([(f, i, 20 * i, 0, 20 * i + 10, 10) for f in range(1, 4) for i in (1, 2)])
    m = evaluate_sequence(gt, gt)
    assert (m["HOTA"], m["DetA"], m["AssA"], m["LocA"], m["HOTA@0.5"]) == pytest.approx((1, 1, 1, 1, 1))


def test_alpha_sweep_with_constant_iou() -> None:
    # IoU 0.62 every frame: a TP for the 12 alphas 0.05..0.60, nothing for the 7 above.
    gt = rows([(f, 1, *BOX) for f in range(1, 4)])
    pred = rows([(f, 7, 0, 0, 10, 6.2) for f in range(1, 4)])
    m = evaluate_sequence(gt, pred)
    assert m["DetA"] == pytest.approx(12 / 19)
    assert m["AssA"] == pytest.approx(12 / 19)
    assert m["HOTA"] == pytest.approx(12 / 19)
    assert m["HOTA@0.5"] == pytest.approx(1.0)
    # LocA is 1 by convention at alphas without any match (as TrackEval).
    assert m["LocA"] == pytest.approx((12 * 0.62 + 7) / 19)


def test_id_switch_association() -> None:
    # Two predicted tracks of 2 frames each cover one 4-frame object: each TP's association Jaccard is
    # 2 / (4 + 2 - 2) = 0.5, detection is perfect.
    gt = rows([(f, 1, *BOX) for f in range(1, 5)])
    pred = rows([(f, 7 if f <= 2 else 8, *BOX) for f in range(1, 5)])
    m = evaluate_sequence(gt, pred)
    assert (m["DetA"], m["AssA"]) == pytest.approx((1.0, 0.5))
    assert m["HOTA"] == pytest.approx(np.sqrt(0.5))


def test_matching_prefers_globally_aligned_track() -> None:
    # Track 7 follows the object (IoU 0.7) all 4 frames; track 8 shows up in frame 4 only, at IoU 0.9.
    # Score 7: align 0.753 * 0.7 > score 8: align 0.127 * 0.9, so 7 stays matched and AssA stays 1.
    gt = rows([(f, 1, 0, 0, 10, 10) for f in range(1, 5)])
    pred = rows([(f, 7, 0, 0, 10, 7) for f in range(1, 5)] + [(4, 8, 0, 0, 10, 9)])
    h = score_sequence(gt, pred).hota
    assert (h.tp[ALPHA_05], h.fp[ALPHA_05], h.fn[ALPHA_05]) == (4, 1, 0)
    assert h.ass_a[ALPHA_05] == pytest.approx(1.0)


def test_all_false_positives_hota() -> None:
    gt = rows([(f, 1, *BOX) for f in range(1, 4)])
    pred = rows([(f, 7, 100, 100, 110, 110) for f in range(1, 4)])
    m = evaluate_sequence(gt, pred)
    assert (m["HOTA"], m["DetA"], m["AssA"], m["HOTA@0.5"]) == (0.0, 0.0, 0.0, 0.0)


def test_combine_weights_by_true_positives() -> None:
    ones, zeros = np.ones(19), np.zeros(19)
    a = HotaCounts(tp=3 * ones, fn=zeros, fp=ones, ass_a=ones, loc_a=0.5 * ones)
    b = HotaCounts(tp=1 * ones, fn=ones, fp=zeros, ass_a=zeros, loc_a=ones)
    c = HotaCounts.combine([a, b])
    np.testing.assert_allclose(c.tp, 4)
    np.testing.assert_allclose(c.ass_a, 0.75)  # (3 * 1 + 1 * 0) / 4
    np.testing.assert_allclose(c.loc_a, 0.625)  # (3 * 0.5 + 1 * 1) / 4
    np.testing.assert_allclose(c.det_a, 4 / 6)
