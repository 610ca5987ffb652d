"""IoU cost and the appearance gallery (eq. 13)."""

from __future__ import annotations

import numpy as np
import pytest

from app.common.boxes import box_iou
from app.track.iou_matching import iou_cost
from app.track.nn_matching import add_to_gallery, gallery_cosine_distance, l2_normalise


def test_iou_values_and_degenerate_boxes():
    a = np.array([[0, 0, 10, 10], [0, 0, -5, 10]], float)  # the second has negative width
    b = np.array([[5, 0, 15, 10], [0, 0, 10, 10], [20, 20, 30, 30]], float)
    got = box_iou(a, b)
    np.testing.assert_allclose(got[0], [50 / 150, 1.0, 0.0])
    np.testing.assert_allclose(got[1], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(iou_cost(a[:1], b[:1]), [[1 - 1 / 3]])
    assert box_iou(np.zeros((0, 4)), b).shape == (0, 3)


def test_gallery_keeps_the_newest_budget_features():
    gallery = None
    for k in range(5):
        gallery = add_to_gallery(gallery, np.full(3, k, np.float32), budget=3)
    assert gallery[:, 0].tolist() == [2, 3, 4]
    assert add_to_gallery(gallery, np.zeros(3), budget=1).shape == (1, 3)


def test_gallery_distance_is_the_smallest_cosine_distance_per_track():
    e = np.eye(3, dtype=np.float32)
    diagonal = l2_normalise(np.array([[1.0, 1.0, 0.0]]))
    galleries = [e[[0]], e[[1, 2]], np.zeros((0, 3), np.float32)]
    features = np.concatenate([e[[2]], diagonal])
    got = gallery_cosine_distance(galleries, features)
    np.testing.assert_allclose(got[0], [1.0, 1 - np.sqrt(0.5)], atol=1e-6)
    np.testing.assert_allclose(got[1], [0.0, 1 - np.sqrt(0.5)], atol=1e-6)
    np.testing.assert_allclose(got[2], [1.0, 1.0])  # an empty gallery is far from everything
    assert gallery_cosine_distance(galleries, np.zeros((0, 3))).shape == (3, 0)


def test_l2_normalise_leaves_zero_rows_alone():
    got = l2_normalise(np.array([[3.0, 4.0], [0.0, 0.0]]))
    np.testing.assert_allclose(got, [[0.6, 0.8], [0.0, 0.0]])
    assert got.dtype == np.float32
    assert np.linalg.norm(got[0]) == pytest.approx(1.0)
