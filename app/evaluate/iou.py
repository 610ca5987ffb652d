"""Pairwise intersection-over-union of axis-aligned boxes, the similarity every MOT metric here is built on."""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(np.float64).eps)
"""Tolerance used by every threshold comparison, so that an IoU of exactly 0.5 counts as 0.5 (as TrackEval)."""


def box_iou(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``boxes_a`` with every box in ``boxes_b``.

    boxes_a: (N, 4) ``x1, y1, x2, y2`` pixels. boxes_b: (M, 4) same.
    Returns (N, M) float64 in [0, 1]. Degenerate boxes (zero area) have IoU 0 with everything, and no
    "+1 pixel" convention is applied (MOTChallenge boxes are continuous, as in TrackEval and motmetrics).
    """
    a = np.asarray(boxes_a, np.float64).reshape(-1, 4)
    b = np.asarray(boxes_b, np.float64).reshape(-1, 4)
    inter_w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    inter_h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    intersection = np.clip(inter_w, 0.0, None) * np.clip(inter_h, 0.0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - intersection
    # A zero-area box would otherwise divide by zero or, with a zero-area partner, give 0/0.
    degenerate = (area_a[:, None] <= EPS) | (area_b[None, :] <= EPS) | (union <= EPS)
    return np.where(degenerate, 0.0, intersection / np.where(union <= EPS, 1.0, union))
