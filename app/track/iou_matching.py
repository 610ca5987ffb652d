"""Intersection-over-union cost between predicted track boxes and detections (the second matching stage)."""

from __future__ import annotations

import numpy as np

from app.common.boxes import box_iou


def iou_cost(track_boxes: np.ndarray, detection_boxes: np.ndarray) -> np.ndarray:
    """IoU distance ``1 - IoU`` (T, N) between predicted track boxes (T, 4) and detection boxes (N, 4)."""
    return 1.0 - box_iou(track_boxes, detection_boxes)
