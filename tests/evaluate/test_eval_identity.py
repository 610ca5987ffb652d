"""IDF1 family by hand."""

from __future__ import annotations

import pytest
from mot_builders import mot_rows as rows

from app.evaluate.mot import evaluate_sequence

BOX = (0, 0, 10, 10)


def test_perfect_tracker_identity() -> None:
    gt = rows([(f, i, 20 * i, 0, 20 * i + 10, 10) for f in range(1, 4) for i in (1, 2)])
    m = evaluate_sequence(gt, gt)
    assert (m["IDF1"], m["IDP"], m["IDR"], m["IDTP"], m["IDFN"], m["IDFP"]) == (1.0, 1.0, 1.0, 6, 0, 0)


def test_id_switch_halves_identity() -> None:
    # gt 1 is tracked by 7 then 8 for two frames each: only one of them can be its identity match.
    gt = rows([(f, 1, *BOX) for f in range(1, 5)])
    pred = rows([(f, 7 if f <= 2 else 8, *BOX) for f in range(1, 5)])
    m = evaluate_sequence(gt, pred)
    assert (m["IDTP"], m["IDFN"], m["IDFP"]) == (2, 2, 2)
    assert m["IDF1"] == pytest.approx(2 / (2 + 1 + 1))


def test_assignment_is_global_not_greedy() -> None:
    # Prediction 7 overlaps gt 1 (3 frames) and gt 2 (2 frames), prediction 8 only gt 1 (2 frames).
    # Greedy 7->1 gives 3; the optimum 7->2, 8->1 gives 4.
    a, b = (0, 0, 10, 10), (50, 0, 60, 10)
    gt = rows([(f, 1, *a) for f in range(1, 6)] + [(f, 2, *b) for f in (4, 5)])
    pred = rows([(f, 7, *a) for f in (1, 2, 3)] + [(f, 7, *b) for f in (4, 5)] + [(f, 8, *a) for f in (4, 5)])
    m = evaluate_sequence(gt, pred)
    assert (m["IDTP"], m["IDFN"], m["IDFP"]) == (4, 3, 3)


def test_no_predictions() -> None:
    gt = rows([(f, 1, *BOX) for f in range(1, 4)])
    m = evaluate_sequence(gt, rows([]))
    assert (m["IDF1"], m["IDTP"], m["IDFN"], m["IDFP"]) == (0.0, 0, 3, 0)
