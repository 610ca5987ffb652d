"""The anchor-based YOLOv5 Detect head: one 1x1 convolution per pyramid level (decoded to boxes in
:mod:`app.detect.decode`)."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


class Detect(nn.Module):
    """Predicts ``na`` anchors x ``(4 box + 1 objectness + nc classes)`` at every cell of each level.

    Inputs: one map ``(B, ch[i], H / stride[i], W / stride[i])`` per level. In eval mode returns each level's
    convolution output ``(B, na * (5 + nc), H_i, W_i)`` as it is (the inference backends, the ONNX export):
    :mod:`app.detect.decode` decodes the rows above a confidence threshold, or all ``N = sum_i na * H_i * W_i``
    rows as YOLOv5's eval output (:func:`app.detect.decode.decode_all`). In training mode returns the same
    logits per level as ``(B, na, H_i, W_i, 5 + nc)``.

    anchors: ``(nl, na, 2)`` buffer of anchor (w, h) in input pixels.
    """

    anchors: torch.Tensor

    def __init__(self, nc: int, anchors_px: list[list[float]], channels: list[int], strides: list[int]) -> None:
        super().__init__()
        self.nc = nc
        self.no = nc + 5
        self.nl = len(anchors_px)
        self.na = len(anchors_px[0]) // 2
        self.strides = tuple(strides)
        self.register_buffer("anchors", torch.tensor(anchors_px, dtype=torch.float32).view(self.nl, self.na, 2))
        self.m = nn.ModuleList(nn.Conv2d(c, self.no * self.na, 1) for c in channels)
        self.fast_convs: list[Callable[[torch.Tensor], torch.Tensor]] | None = None
        """Set by :func:`app.detect.onednn.use_onednn` for CPU inference (same maths as ``m``)."""

    def level_convs(self) -> list[nn.Conv2d]:
        """``m``'s 1x1 convolutions, one per pyramid level."""
        return [conv for conv in self.m if isinstance(conv, nn.Conv2d)]

    def forward(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        maps = []
        fast_convs = self.fast_convs
        for i, (x, conv) in enumerate(zip(xs, self.level_convs())):
            x = x.to(conv.weight.dtype)  # a bfloat16/float16 network feeds a float32 head
            if fast_convs is not None and x.device.type == "cpu" and not torch.jit.is_tracing():
                maps.append(fast_convs[i](x))
            else:
                maps.append(conv(x))
        if not self.training:
            return maps
        return [y.view(y.shape[0], self.na, self.no, *y.shape[2:]).permute(0, 1, 3, 4, 2) for y in maps]
