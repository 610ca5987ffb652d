"""Intersection-over-union cost between predicted track boxes and detections (the second matching stage)."""

from __future__ import annotations

import numpy as np


def iou(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """Pairwise IoU (A, B) of boxes (A, 4) and (B, 4), ``x1, y1, x2, y2`` pixels.

    Boxes with non-positive width or height (a shrinking Kalman prediction can produce them) have zero area
    and zero overlap, never a negative one.

    >>> iou(np.array([[0, 0, 2, 2]]), np.array([[1, 0, 3, 2], [5, 5, 6, 6]])).round(3)
    array([[0.333, 0.   ]])
    """
    a = np.asarray(boxes_a, np.float64).reshape(-1, 4)
    b = np.asarray(boxes_b, np.float64).reshape(-1, 4)
    top_left = np.maximum(a[:, None, :2], b[None, :, :2])
    bottom_right = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(bottom_right - top_left, 0.0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0.0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0.0, None), axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def iou_cost(track_boxes: np.ndarray, detection_boxes: np.ndarray) -> np.ndarray:
    """IoU distance ``1 - IoU`` (T, N) between predicted track boxes (T, 4) and detection boxes (N, 4)."""
    return 1.0 - iou(track_boxes, detection_boxes)
