"""A small CNN that tells vehicle types apart on letterboxed crops.

Why its own network rather than a head on the ReID embedder's features: the ResNet36 embedder (paper Table 3)
sees crops stretched to 64 x 128, which erases the box's height-to-length ratio, and it was trained to separate
individual vehicles (mostly by colour), the opposite of what a type classifier needs. Four stride-2
convolution blocks on a 32 x 32 letterbox (:mod:`app.classify.crops`) are enough for a few classes learnt from a
few dozen labelled tracks, and train in seconds on a CPU.
"""

from __future__ import annotations

import torch
from torch import nn


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class TypeNet(nn.Module):
    """(N, 3, S, S) normalised RGB crops -> (N, num_classes) logits.

    width: channels of the first block, doubled by each of the next three (16: about 0.3 M parameters).
    """

    def __init__(self, num_classes: int, width: int = 16) -> None:
        super().__init__()
        self.num_classes, self.width = int(num_classes), int(width)
        w = self.width
        self.features = nn.Sequential(_block(3, w), _block(w, 2 * w), _block(2 * w, 4 * w), _block(4 * w, 8 * w))
        self.head = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(0.2), nn.Linear(8 * w, num_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))
