"""Intersection over union of axis-aligned boxes: the one IoU that matching (track), suppression (detect) and the
metrics (evaluate) share."""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(np.float64).eps)
"""Tolerance of IoU threshold comparisons, so that an IoU of exactly 0.5 counts as 0.5 (as TrackEval)."""


def box_iou(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``boxes_a`` with every box in ``boxes_b``.

    boxes_a: (N, 4) ``x1, y1, x2, y2`` pixels. boxes_b: (M, 4) same. Returns (N, M) float64 in [0, 1].
    Boxes with non-positive width or height (a shrinking Kalman prediction can produce them) have zero area and
    IoU 0 with everything, never a negative one. No "+1 pixel" convention: boxes are continuous, as in TrackEval
    and motmetrics.

    >>> box_iou(np.array([[0, 0, 2, 2]]), np.array([[1, 0, 3, 2], [5, 5, 6, 6]])).round(3)
    array([[0.333, 0.   ]])
    """
    a = np.asarray(boxes_a, np.float64).reshape(-1, 4)
    b = np.asarray(boxes_b, np.float64).reshape(-1, 4)
    inter_w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    inter_h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    intersection = np.maximum(inter_w, 0.0) * np.maximum(inter_h, 0.0)
    area_a = np.maximum(a[:, 2] - a[:, 0], 0.0) * np.maximum(a[:, 3] - a[:, 1], 0.0)
    area_b = np.maximum(b[:, 2] - b[:, 0], 0.0) * np.maximum(b[:, 3] - b[:, 1], 0.0)
    union = area_a[:, None] + area_b[None, :] - intersection
    degenerate = (area_a[:, None] <= EPS) | (area_b[None, :] <= EPS) | (union <= EPS)
    return np.where(degenerate, 0.0, intersection / np.where(degenerate, 1.0, union))
