"""Invariants of the metrics on random small sequences (hypothesis), and the identity optimum by brute force."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mot_builders import mot_rows

from app.evaluate.frames import pair_frames
from app.evaluate.identity import identity_counts, overlap_counts
from app.evaluate.mot import evaluate_sequence


@st.composite
def sequences(draw, max_frames: int = 6, max_ids: int = 4) -> list[tuple[float, ...]]:
    """Rows ``(frame, id, x1, y1, x2, y2)``: each id present in a random subset of frames, on a coarse grid
    so that boxes of different tracks overlap often."""
    rows = []
    for track in range(draw(st.integers(0, max_ids))):
        for frame in range(1, max_frames + 1):
            if draw(st.booleans()):
                x, y = draw(st.integers(0, 6)) * 4.0, draw(st.integers(0, 3)) * 4.0
                rows.append((frame, track, x, y, x + 10.0, y + 10.0))
    return rows


@settings(max_examples=60, deadline=None)
@given(gt_rows=sequences(), pred_rows=sequences())
def test_counts_are_consistent(gt_rows, pred_rows) -> None:
    gt, pred = mot_rows(gt_rows), mot_rows(pred_rows)
    m = evaluate_sequence(gt, pred)
    assert m["CLR_TP"] + m["CLR_FN"] == len(gt) and m["CLR_TP"] + m["CLR_FP"] == len(pred)
    assert m["IDTP"] + m["IDFN"] == len(gt) and m["IDTP"] + m["IDFP"] == len(pred)
    assert m["MT"] + m["PT"] + m["ML"] == len(np.unique(gt.ids))
    assert m["MOTA"] <= 1.0
    for key in ("MOTP", "IDF1", "HOTA", "DetA", "AssA", "LocA", "HOTA@0.5"):
        assert 0.0 <= m[key] <= 1.0 + 1e-12, key


@settings(max_examples=40, deadline=None)
@given(gt_rows=sequences())
def test_perfect_tracker_scores_one_whatever_the_ids(gt_rows) -> None:
    gt = mot_rows(gt_rows)
    if len(gt) == 0:
        return
    # Any relabelling of the track ids is still a perfect tracker.
    pred = mot_rows([(f, 100 - i, x1, y1, x2, y2) for f, i, x1, y1, x2, y2 in gt_rows])
    m = evaluate_sequence(gt, pred)
    # (Frag is not checked: an object that leaves and re-enters the view starts a new stretch, as TrackEval.)
    assert (m["MOTA"], m["IDSW"], m["IDF1"], m["MT"]) == (1.0, 0, 1.0, len(np.unique(gt.ids)))
    assert abs(m["HOTA"] - 1.0) < 1e-12


@settings(max_examples=60, deadline=None)
@given(gt_rows=sequences(max_ids=3), pred_rows=sequences(max_ids=3))
def test_idtp_is_the_best_one_to_one_assignment(gt_rows, pred_rows) -> None:
    seq = pair_frames(mot_rows(gt_rows), mot_rows(pred_rows))
    overlap = overlap_counts(seq, 0.5)
    n_gt, n_pred = overlap.shape
    # Try every injective map of the smaller side into the larger one.
    if n_gt <= n_pred:
        best = max(
            (sum(overlap[i, j] for i, j in enumerate(p)) for p in itertools.permutations(range(n_pred), n_gt)),
            default=0,
        )
    else:
        best = max(sum(overlap[i, j] for j, i in enumerate(p)) for p in itertools.permutations(range(n_gt), n_pred))
    assert identity_counts(seq).idtp == best
