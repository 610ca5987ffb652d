"""Rank-1 and mAP on hand-built features, and the junk rule for same-track same-frame matches."""

from __future__ import annotations

import numpy as np
import pytest

from app.reid.dataset import CropSet
from app.reid.evaluate import retrieval_metrics


def crop_set(identity, source=None, frame=None) -> CropSet:
    n = len(identity)
    return CropSet(
        np.zeros((n, 2, 2, 3), np.uint8),
        np.asarray(identity, np.int64),
        np.zeros(n, np.int64) if source is None else np.asarray(source, np.int64),
        np.arange(n, dtype=np.int64) if frame is None else np.asarray(frame, np.int64),
    )


def unit(angles_deg) -> np.ndarray:
    a = np.radians(np.asarray(angles_deg, np.float64))
    return np.stack([np.cos(a), np.sin(a)], axis=1).astype(np.float32)


def test_perfect_and_known_average_precision():
    gallery = crop_set([0, 0, 1, 1], frame=[10, 20, 30, 40])
    gallery_f = unit([0, 5, 90, 95])
    query = crop_set([0, 1], frame=[100, 200])
    assert retrieval_metrics(unit([2, 92]), query, gallery_f, gallery)["mAP"] == pytest.approx(1.0)
    # From 30 deg the gallery ranks 40 deg (id 1), then 0 and 60 deg (id 0, tied), then 95 deg:
    # hits at ranks 2 and 3, AP = (1/2 + 2/3) / 2, rank-1 a miss.
    gallery_f2 = unit([0, 60, 40, 95])
    scores = retrieval_metrics(unit([30]), crop_set([0], frame=[100]), gallery_f2, gallery)
    assert scores["rank1"] == 0.0 and scores["rank5"] == 1.0
    assert scores["mAP"] == pytest.approx((1 / 2 + 2 / 3) / 2)


def test_same_track_same_frame_is_junk():
    gallery = crop_set([0, 0, 1], source=[0, 0, 0], frame=[5, 50, 6])
    gallery_f = unit([0, 80, 20])
    query = crop_set([0], source=[0], frame=[5])
    query_f = unit([0])
    # With gap 1, the identical crop (frame 5) is junk; the next is id 1 (20 deg) before id 0 (80 deg).
    assert retrieval_metrics(query_f, query, gallery_f, gallery, min_frame_gap=1)["rank1"] == 0.0
    # Without junk removal (a query from another source) it would be a trivial hit.
    other_source = crop_set([0], source=[1], frame=[5])
    assert retrieval_metrics(query_f, other_source, gallery_f, gallery)["rank1"] == 1.0
    # A gap wider than the track leaves no true match: the query is skipped.
    assert retrieval_metrics(query_f, query, gallery_f, gallery, min_frame_gap=100)["queries"] == 0
