"""Confidence filtering and class-aware non-maximum suppression of decoded Detect rows.

The rows come from :func:`app.detect.decode.candidate_rows`, a few hundred per image at most, and everything
here is numpy. Small torch reductions would each start the intra-op thread pool, which on a busy 2-core machine
cost milliseconds apiece (``max`` over 130 x 80 scores: 3.3 ms with 2 threads, 0.12 ms with 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.common.boxes import box_iou

MAX_WH = 7680
"""Class offset (pixels) that separates the classes' boxes so one NMS pass never suppresses across classes."""


@dataclass(frozen=True)
class Boxes:
    """Boxes of one image after NMS, best first. xyxy: (K, 4) input pixels; conf: (K,); cls: (K,) int64."""

    xyxy: np.ndarray
    conf: np.ndarray
    cls: np.ndarray


def nms(
    boxes: np.ndarray,
    scores: np.ndarray,
    iou_threshold: float,
    max_keep: int | None = None,
    groups: np.ndarray | None = None,
) -> np.ndarray:
    """Greedy NMS: indices of kept boxes, best score first; a box goes when its IoU with a kept one exceeds the
    threshold. ``boxes`` (N, 4) xyxy, ``scores`` (N,). One vectorised step per kept box, at most ``max_keep``.
    ``groups`` (N,): a kept box suppresses only boxes of other groups (None: every box)."""
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size and (max_keep is None or len(keep) < max_keep):
        best = order[0]
        keep.append(int(best))
        rest = order[1:]
        spared = box_iou(boxes[best], boxes[rest])[0] <= iou_threshold
        if groups is not None:
            spared |= groups[rest] == groups[best]
        order = rest[spared]
    return np.asarray(keep, np.int64)


def xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    """``(N, 4)`` centre x, centre y, width, height -> ``(N, 4)`` x1, y1, x2, y2."""
    half = xywh[:, 2:] / 2
    return np.concatenate((xywh[:, :2] - half, xywh[:, :2] + half), 1)


def suppress(
    prediction: np.ndarray,
    conf_threshold: float,
    iou_threshold: float,
    kept_classes: np.ndarray | None = None,
    max_det: int = 300,
    max_nms: int = 30000,
) -> Boxes:
    """Detections of one image from its raw Detect rows, as the reference YOLOv5 computes them.

    prediction: ``(N, 5 + nc)`` rows ``[x, y, w, h, objectness, class probabilities...]`` in input pixels
    (all of an image's rows, or its :func:`app.detect.decode.candidate_rows`). A row's confidence is objectness
    times its best class probability over all ``nc`` classes; rows at or below ``conf_threshold`` go, then rows
    whose best class is not in ``kept_classes`` (``(nc,)`` bool; None keeps all), then NMS within each class at
    ``iou_threshold``, keeping at most ``max_det``.
    """
    candidates = prediction[prediction[:, 4] > conf_threshold]
    scores = candidates[:, 5:] * candidates[:, 4:5]
    cls = scores.argmax(1)
    class_conf = scores[np.arange(len(scores)), cls]
    keep = class_conf > conf_threshold
    if kept_classes is not None:
        keep &= kept_classes[cls]
    candidates, class_conf, cls = candidates[keep], class_conf[keep], cls[keep]
    if len(candidates) > max_nms:
        top = np.argsort(-class_conf, kind="stable")[:max_nms]
        candidates, class_conf, cls = candidates[top], class_conf[top], cls[top]
    xyxy = xywh_to_xyxy(candidates[:, :4])
    kept = nms(xyxy + cls[:, None].astype(xyxy.dtype) * MAX_WH, class_conf, iou_threshold, max_det)
    return Boxes(xyxy[kept], class_conf[kept], cls[kept].astype(np.int64))


def merge_sizes(parts: list[Boxes], iou_threshold: float) -> Boxes:
    """One image's boxes found at several letterbox sizes (each part after its own NMS, all in source pixels) as one
    set, best first: a box goes when it overlaps a kept box of another part by more than ``iou_threshold``, whatever
    their classes, since one vehicle seen at two sizes is one vehicle (within a part the NMS has run already)."""
    xyxy = np.concatenate([part.xyxy for part in parts]).astype(np.float32)
    conf = np.concatenate([part.conf for part in parts])
    cls = np.concatenate([part.cls for part in parts]).astype(np.int64)
    size = np.concatenate([np.full(len(part.conf), i) for i, part in enumerate(parts)])
    kept = nms(xyxy, conf, iou_threshold, groups=size)
    return Boxes(xyxy[kept], conf[kept], cls[kept])
