"""Confidence filtering and class-aware non-maximum suppression of raw Detect output, in plain torch."""

from __future__ import annotations

from dataclasses import dataclass

import torch

MAX_WH = 7680
"""Class offset (pixels) that separates the classes' boxes so one NMS pass never suppresses across classes."""


@dataclass(frozen=True)
class Boxes:
    """Boxes of one image after NMS, best first. xyxy: (K, 4) input pixels; conf: (K,); cls: (K,) int64."""

    xyxy: torch.Tensor
    conf: torch.Tensor
    cls: torch.Tensor


def box_iou(box: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """IoU of one ``(4,)`` xyxy box with ``(N, 4)`` boxes -> ``(N,)``."""
    iw = (torch.minimum(box[2], boxes[:, 2]) - torch.maximum(box[0], boxes[:, 0])).clamp(min=0)
    ih = (torch.minimum(box[3], boxes[:, 3]) - torch.maximum(box[1], boxes[:, 1])).clamp(min=0)
    inter = iw * ih
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / (area + areas - inter)


def nms(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float, max_keep: int | None = None) -> torch.Tensor:
    """Greedy NMS: indices of kept boxes, best score first; a box goes when its IoU with a kept one exceeds the
    threshold. ``boxes`` (N, 4) xyxy, ``scores`` (N,). One vectorised step per kept box, at most ``max_keep``."""
    order = torch.sort(scores, descending=True, stable=True).indices
    keep = []
    while order.numel() and (max_keep is None or len(keep) < max_keep):
        best = order[0]
        keep.append(best)
        if order.numel() == 1:
            break
        rest = order[1:]
        order = rest[box_iou(boxes[best], boxes[rest]) <= iou_threshold]
    return torch.stack(keep) if keep else torch.zeros(0, dtype=torch.long, device=boxes.device)


def xywh_to_xyxy(xywh: torch.Tensor) -> torch.Tensor:
    """``(N, 4)`` centre x, centre y, width, height -> ``(N, 4)`` x1, y1, x2, y2."""
    half = xywh[:, 2:] / 2
    return torch.cat((xywh[:, :2] - half, xywh[:, :2] + half), 1)


def suppress(
    prediction: torch.Tensor,
    conf_threshold: float,
    iou_threshold: float,
    kept_classes: torch.Tensor | None = None,
    max_det: int = 300,
    max_nms: int = 30000,
) -> Boxes:
    """Detections of one image from its raw Detect rows, as the reference YOLOv5 computes them.

    prediction: ``(N, 5 + nc)`` rows ``[x, y, w, h, objectness, class probabilities...]`` in input pixels.
    A row's confidence is objectness times its best class probability over all ``nc`` classes; rows at or
    below ``conf_threshold`` go, then rows whose best class is not in ``kept_classes`` (``(nc,)`` bool; None
    keeps all), then NMS within each class at ``iou_threshold``, keeping at most ``max_det``.
    """
    candidates = prediction[prediction[:, 4] > conf_threshold]
    class_conf, cls = (candidates[:, 5:] * candidates[:, 4:5]).max(1)
    keep = class_conf > conf_threshold
    if kept_classes is not None:
        keep &= kept_classes[cls]
    candidates, class_conf, cls = candidates[keep], class_conf[keep], cls[keep]
    if len(candidates) > max_nms:
        top = class_conf.topk(max_nms).indices
        candidates, class_conf, cls = candidates[top], class_conf[top], cls[top]
    xyxy = xywh_to_xyxy(candidates[:, :4])
    kept = nms(xyxy + cls[:, None].to(xyxy.dtype) * MAX_WH, class_conf, iou_threshold, max_det)
    return Boxes(xyxy[kept], class_conf[kept], cls[kept])
