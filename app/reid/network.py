"""ReID networks assembled from a layer table (paper Tables 2 and 3), plus the training-only classifier.

A table is a tuple of :class:`Layer` rows, one per row of the paper's table; the original DeepSORT CNN
(:mod:`app.reid.deepsort_cnn`) and the improved ResNet36 (:mod:`app.reid.resnet36`) differ only by their rows.
Every net maps ``(N, 3, H, W)`` float crops to ``(N, dim)`` L2-normalised features: the table's layers, then
adaptive average pooling to ``(N, C, 1, 1)`` (paper 5.1: any input size), then the Dense row (Linear + BN).

Example::

    net = ReidNet(TABLE_3, dim=512)
    features = net(torch.randn(8, 3, 64, 128))      # (8, 512), each row of unit length
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class Layer:
    """One row of a layer table.

    kind: ``conv`` (3x3 conv + BN + ReLU), ``maxpool`` (3x3 max pool) or ``residual`` (a basic block of two
    3x3 convs with an identity, or 1x1-projection, shortcut). channels: output channels at ``width=32``.
    stride: spatial down-sampling of the row (1 or 2).
    """

    kind: str
    channels: int
    stride: int = 1


class ConvBnRelu(nn.Sequential):
    """3x3 convolution, batch norm, ReLU: (N, c_in, H, W) -> (N, c_out, H / stride, W / stride)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__(nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class Residual(nn.Module):
    """Basic residual block: (N, c_in, H, W) -> (N, c_out, H / stride, W / stride).

    ``relu(bn(conv(relu(bn(conv(x))))) + shortcut(x))``; the shortcut is a strided 1x1 conv + BN when the
    shape changes, the identity otherwise.
    """

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = ConvBnRelu(c_in, c_out, stride)
        self.conv2 = nn.Sequential(nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False), nn.BatchNorm2d(c_out))
        self.shortcut = (
            nn.Identity()
            if stride == 1 and c_in == c_out
            else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.conv2(self.conv1(x)) + self.shortcut(x), inplace=True)


def _build_layer(row: Layer, c_in: int, c_out: int) -> nn.Module:
    if row.kind == "conv":
        return ConvBnRelu(c_in, c_out, row.stride)
    if row.kind == "maxpool":
        if c_in != c_out:
            raise ValueError(f"a maxpool row keeps the channels, got {c_in} -> {c_out}")
        return nn.MaxPool2d(3, row.stride, 1)
    if row.kind == "residual":
        return Residual(c_in, c_out, row.stride)
    raise ValueError(f"unknown layer kind {row.kind!r}")


class ReidNet(nn.Module):
    """Appearance feature network built from a layer table.

    table: the rows (Table 2 or 3). dim: length of the output feature (the Dense row). width: channels of the
    first row; every row's channels scale by ``width / 32`` (32 = the paper's tables), so a narrower net keeps
    the table's structure. forward: (N, 3, H, W) float -> (N, dim) float, rows L2-normalised.
    """

    def __init__(self, table: tuple[Layer, ...], dim: int, width: int = 32, in_channels: int = 3) -> None:
        super().__init__()
        if width < 1 or dim < 1:
            raise ValueError(f"width and dim must be >= 1, got width={width}, dim={dim}")
        self.dim = dim
        self.width = width
        layers: list[nn.Module] = []
        c_in = in_channels
        for row in table:
            c_out = max(1, math.ceil(row.channels * width / 32)) if row.kind != "maxpool" else c_in
            layers.append(_build_layer(row, c_in, c_out))
            c_in = c_out
        self.features = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(1)  # paper 5.1: adaptive instead of fixed average pooling
        self.dense = nn.Linear(c_in, dim, bias=False)
        self.dense_bn = nn.BatchNorm1d(dim)
        self.out_channels = c_in

    def feature_maps(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) -> (N, C, H / s, W / s), the last table row's output (s: product of the strides)."""
        return self.features(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = self.pool(self.feature_maps(x)).flatten(1)  # (N, C)
        return F.normalize(self.dense_bn(self.dense(pooled)), dim=1)


class ReidNetClass(Protocol):
    """A table's network class (:class:`app.reid.resnet36.ResNet36`, :class:`app.reid.deepsort_cnn.DeepSortCNN`):
    built from a width and a feature length, each with the paper's default."""

    def __call__(self, width: int = ..., dim: int = ...) -> ReidNet: ...


class CosineClassifier(nn.Module):
    """Training-only identity classifier on unit features: logits = scale * cos(feature, class weight).

    (N, dim) unit features -> (N, num_classes) logits. A cosine softmax (as in DeepSORT's cosine metric
    learning) pulls features towards a per-identity direction, the same geometry the tracker's cosine distance
    uses. Not part of an embedder checkpoint.
    """

    def __init__(self, dim: int, num_classes: int, scale: float = 16.0) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(num_classes, dim) * 0.01)
        self.log_scale = nn.Parameter(torch.tensor(math.log(scale)))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.log_scale.exp() * features @ F.normalize(self.weight, dim=1).T
