"""The YOLOv5 training loss: anchor matching, CIoU box loss, BCE objectness and class losses.

Anchor matching (:func:`match_anchors`): a target is assigned to every anchor of every level whose width and
height ratios to the target are all within ``anchor_t`` (4: the head can stretch an anchor up to 4x, see
:class:`app.detect.head.Detect`), in its own grid cell and in the two neighbouring cells nearest to its centre
(left or right, up or down), because the head's centre offset spans ``(-0.5, 1.5)`` cells.

Loss (:class:`YoloLoss`): per level, ``1 - CIoU`` of the matched predictions; BCE of objectness against the
CIoU of each matched prediction (0 elsewhere), weighted by the level balance (4.0, 1.0, 0.4 for P3-P5); BCE of
the one-hot class vector at matched predictions. Total ``(box_gain * box + obj_gain * obj + cls_gain * cls) *
batch size``, with YOLOv5's gains scaled to the number of classes, levels and the input size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from app.config import LossGains
from app.detect.head import Detect

NEIGHBOUR_OFFSETS = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=torch.float32)
"""Cell offsets tried for each target, as (dx, dy) subtracted from its centre times 0.5: own cell, left, up,
right, down."""


@dataclass(frozen=True)
class LevelTargets:
    """Targets matched to one level, K rows. image, anchor, gy, gx: (K,) int64 indices into the level's
    ``(B, na, ny, nx)`` predictions; box: (K, 4) target ``[x - gx, y - gy, w, h]`` in grid cells (x in
    (-0.5, 1.5)); anchor_wh: (K, 2) the matched anchor's size in grid cells; cls: (K,) int64."""

    image: torch.Tensor
    anchor: torch.Tensor
    gy: torch.Tensor
    gx: torch.Tensor
    box: torch.Tensor
    anchor_wh: torch.Tensor
    cls: torch.Tensor


def match_anchors(
    targets: torch.Tensor,
    anchors_px: torch.Tensor,
    strides: tuple[int, ...],
    grid_shapes: list[tuple[int, int]],
    anchor_t: float = 4.0,
) -> list[LevelTargets]:
    """Assign targets to (level, anchor, cell) predictions, as YOLOv5 does.

    targets: (M, 6) ``[image index, cls, cx, cy, w, h]`` in input pixels. anchors_px: (nl, na, 2) anchor sizes
    in input pixels. grid_shapes: (ny, nx) of each level. Returns one :class:`LevelTargets` per level.
    """
    device = targets.device
    offsets = NEIGHBOUR_OFFSETS.to(device) * 0.5
    levels = []
    for i, stride in enumerate(strides):
        ny, nx = grid_shapes[i]
        anchors = anchors_px[i].to(device) / stride  # (na, 2) grid cells
        xywh = targets[:, 2:6] / stride  # (M, 4) grid cells
        ratio = xywh[None, :, 2:4] / anchors[:, None]  # (na, M, 2)
        fits = torch.max(ratio, 1 / ratio).amax(2) < anchor_t  # (na, M)
        anchor_idx, target_idx = fits.nonzero(as_tuple=True)
        xy = xywh[target_idx, :2]  # (K0, 2)
        flipped = torch.tensor([nx, ny], device=device) - xy
        left_up = (xy % 1 < 0.5) & (xy > 1)  # neighbour on the left (x) / above (y)
        right_down = (flipped % 1 < 0.5) & (flipped > 1)
        use = torch.stack(
            [torch.ones_like(left_up[:, 0]), left_up[:, 0], left_up[:, 1], right_down[:, 0], right_down[:, 1]]
        )  # (5, K0)
        which, k = use.nonzero(as_tuple=True)
        centre = xy[k]
        cell = (centre - offsets[which]).long()
        gx, gy = cell[:, 0].clamp(0, nx - 1), cell[:, 1].clamp(0, ny - 1)
        t = target_idx[k]
        box = torch.cat([centre - torch.stack([gx, gy], 1), xywh[t, 2:4]], 1)
        levels.append(
            LevelTargets(targets[t, 0].long(), anchor_idx[k], gy, gx, box, anchors[anchor_idx[k]], targets[t, 1].long())
        )
    return levels


def bbox_ciou(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of (K, 4) ``[cx, cy, w, h]`` box pairs -> (K,): IoU minus the normalised centre distance and
    the aspect-ratio consistency term (Zheng et al., 2020)."""
    a1, a2 = a[:, :2] - a[:, 2:] / 2, a[:, :2] + a[:, 2:] / 2
    b1, b2 = b[:, :2] - b[:, 2:] / 2, b[:, :2] + b[:, 2:] / 2
    wh_inter = (torch.minimum(a2, b2) - torch.maximum(a1, b1)).clamp(min=0)
    inter = wh_inter[:, 0] * wh_inter[:, 1]
    wa, ha = a[:, 2], a[:, 3] + eps
    wb, hb = b[:, 2], b[:, 3] + eps
    union = wa * ha + wb * hb - inter + eps
    iou = inter / union
    enclose = torch.maximum(a2, b2) - torch.minimum(a1, b1)
    diagonal2 = enclose[:, 0] ** 2 + enclose[:, 1] ** 2 + eps
    centre2 = ((b[:, :2] - a[:, :2]) ** 2).sum(1)
    v = (4 / math.pi**2) * (torch.atan(wb / hb) - torch.atan(wa / ha)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (centre2 / diagonal2 + v * alpha)


class YoloLoss:
    """``loss(outputs, targets) -> (total, parts)``.

    outputs: the training-mode Detect output, one ``(B, na, ny, nx, 5 + nc)`` logit tensor per level;
    targets: (M, 6) ``[image index, cls, cx, cy, w, h]`` in input pixels. total: scalar to backpropagate;
    parts: (3,) detached ``[box, obj, cls]`` losses (each already times its gain, not times the batch size).
    """

    def __init__(self, head: Detect, img_size: int, gains: LossGains = LossGains()) -> None:
        self.head = head
        self.nc = head.nc
        self.gains = gains.scaled(head.nc, head.nl, img_size)
        self.bce = nn.BCEWithLogitsLoss()

    def __call__(self, outputs: list[torch.Tensor], targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        device = outputs[0].device
        grid_shapes = [(p.shape[2], p.shape[3]) for p in outputs]
        matched = match_anchors(
            targets.to(device), self.head.anchors, self.head.strides, grid_shapes, self.gains.anchor_t
        )
        box_loss = torch.zeros((), device=device)
        obj_loss = torch.zeros((), device=device)
        cls_loss = torch.zeros((), device=device)
        for level, (prediction, t) in enumerate(zip(outputs, matched)):
            prediction = prediction.float()
            objectness_target = torch.zeros(prediction.shape[:4], device=device)
            if len(t.image):
                p = prediction[t.image, t.anchor, t.gy, t.gx]  # (K, 5 + nc)
                xy = p[:, :2].sigmoid() * 2 - 0.5
                wh = (p[:, 2:4].sigmoid() * 2) ** 2 * t.anchor_wh
                ciou = bbox_ciou(torch.cat([xy, wh], 1), t.box)
                box_loss = box_loss + (1.0 - ciou).mean()
                objectness_target[t.image, t.anchor, t.gy, t.gx] = ciou.detach().clamp(min=0)
                if self.nc > 1:
                    one_hot = torch.zeros_like(p[:, 5:])
                    one_hot[torch.arange(len(t.cls), device=device), t.cls] = 1.0
                    cls_loss = cls_loss + self.bce(p[:, 5:], one_hot)
            obj_loss = obj_loss + self.bce(prediction[..., 4], objectness_target) * self.gains.balance[level]
        parts = torch.stack([box_loss * self.gains.box, obj_loss * self.gains.obj, cls_loss * self.gains.cls])
        return parts.sum() * outputs[0].shape[0], parts.detach()
