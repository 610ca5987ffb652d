"""YOLOv5 anchor matching on a hand case, CIoU values, and the loss going down on one batch."""

from __future__ import annotations

import math

import pytest
import torch

from app.config import Hyper
from app.detect.architectures import COCO_ANCHORS
from app.detect.model import build_model
from app.train.detector import make_optimizer
from app.train.init import initialise_head_biases
from app.train.loss import YoloLoss, bbox_ciou, match_anchors

ANCHORS = torch.tensor(COCO_ANCHORS, dtype=torch.float32).view(3, 3, 2)
STRIDES = (8, 16, 32)
GRIDS = [(8, 8), (4, 4), (2, 2)]  # a 64 x 64 input


def rows(level) -> set[tuple]:
    return {(int(b), int(a), int(y), int(x)) for b, a, y, x in zip(level.image, level.anchor, level.gy, level.gx)}


def test_anchor_matching_hand_case():
    targets = torch.tensor(
        [
            # image, cls, cx, cy, w, h (px). At stride 8: centre (2.6, 3.375) cells, size 1.5 x 1.75 cells.
            [0, 1, 20.8, 27.0, 12.0, 14.0],
            # centre (0.25, 7.5): next to the left edge and exactly mid-cell vertically, so no neighbour cells.
            [1, 0, 2.0, 60.0, 10.0, 13.0],
        ]
    )
    p3, p4, p5 = match_anchors(targets, ANCHORS, STRIDES, GRIDS, anchor_t=4.0)
    # All three P3 anchors are within 4x of both targets in width and height; the P4/P5 anchors are not.
    assert len(p4.image) == 0 and len(p5.image) == 0
    # Target 0: its own cell (x 2, y 3), the right neighbour (x frac 0.6 > 0.5) and the upper one (y frac 0.375).
    own, right, up = (3, 2), (3, 3), (2, 2)
    expected = {(0, a, y, x) for a in range(3) for (y, x) in (own, right, up)} | {(1, a, 7, 0) for a in range(3)}
    assert rows(p3) == expected and len(p3.image) == 12
    for k in range(len(p3.image)):
        key = (int(p3.image[k]), int(p3.gy[k]), int(p3.gx[k]))
        offset = {(0, 3, 2): (0.6, 0.375), (0, 3, 3): (-0.4, 0.375), (0, 2, 2): (0.6, 1.375), (1, 7, 0): (0.25, 0.5)}
        assert p3.box[k, :2].tolist() == pytest.approx(offset[key])
        assert p3.box[k, 2:].tolist() == pytest.approx([1.5, 1.75] if key[0] == 0 else [1.25, 1.625])
        assert p3.anchor_wh[k].tolist() == pytest.approx((ANCHORS[0, p3.anchor[k]] / 8).tolist())
    assert sorted(p3.cls.tolist()) == [0, 0, 0] + [1] * 9


def test_anchor_ratio_threshold_excludes_far_shapes():
    # 40 x 10 px at stride 8 is 5 x 1.25 cells: anchor 0 (1.25 x 1.6 cells) is 4x too narrow, anchors 1
    # (2 x 3.75: ratios 2.5 and 3) and 2 (4.1 x 2.9: ratios 1.2 and 2.3) are within 4x.
    targets = torch.tensor([[0, 0, 32.0, 32.0, 40.0, 10.0]])
    p3 = match_anchors(targets, ANCHORS, STRIDES, GRIDS, anchor_t=4.0)[0]
    assert set(p3.anchor.tolist()) == {1, 2}
    assert match_anchors(targets, ANCHORS, STRIDES, GRIDS, anchor_t=1.5)[0].image.numel() == 0


def test_ciou_hand_values():
    a = torch.tensor([[0.0, 0.0, 2.0, 2.0]])
    assert bbox_ciou(a, a).item() == pytest.approx(1.0, abs=1e-6)
    # IoU 1/3, centres 1 apart, enclosing box 3 x 2 (diagonal^2 = 13), same aspect: 1/3 - 1/13
    assert bbox_ciou(a, torch.tensor([[1.0, 0.0, 2.0, 2.0]])).item() == pytest.approx(1 / 3 - 1 / 13, abs=1e-5)
    # same centre and area ratio 1/2 with different aspect: IoU 1/2 minus the aspect term v * alpha
    b = torch.tensor([[0.0, 0.0, 2.0, 1.0]])
    v = 4 / math.pi**2 * (math.atan(2.0) - math.atan(1.0)) ** 2
    alpha = v / (v - 0.5 + 1)
    assert bbox_ciou(a, b).item() == pytest.approx(0.5 - v * alpha, abs=1e-5)


def test_loss_is_finite_and_decreases_on_one_batch():
    torch.manual_seed(0)
    model = build_model("yolov5n", 4).train()
    initialise_head_biases(model.head)
    images = torch.full((2, 3, 64, 64), 0.45)
    images[0, :, 10:30, 16:46] = torch.tensor([0.9, 0.1, 0.1])[:, None, None]
    images[1, :, 36:56, 6:26] = torch.tensor([0.1, 0.1, 0.9])[:, None, None]
    targets = torch.tensor([[0, 2, 31.0, 20.0, 30.0, 20.0], [1, 1, 16.0, 46.0, 20.0, 20.0]])
    loss_fn = YoloLoss(model.head, 64)
    optimizer = make_optimizer(model, Hyper(optimizer="AdamW", lr0=2e-3), batch=2)
    losses = []
    for _ in range(8):
        loss, parts = loss_fn(model(images), targets)
        assert torch.isfinite(loss) and torch.isfinite(parts).all() and (parts > 0).all()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert max(losses[-3:]) < 0.85 * losses[0], losses
    assert sum(b < a for a, b in zip(losses, losses[1:])) >= 5, losses


def test_loss_without_targets_is_objectness_only():
    model = build_model("yolov5n", 4).train()
    loss, parts = YoloLoss(model.head, 64)(model(torch.rand(1, 3, 64, 64)), torch.zeros(0, 6))
    assert torch.isfinite(loss) and parts[0] == 0 and parts[2] == 0 and parts[1] > 0
