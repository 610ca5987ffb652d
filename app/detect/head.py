"""The anchor-based YOLOv5 Detect head: one 1x1 convolution per pyramid level, decoded to boxes in input pixels."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


class Detect(nn.Module):
    """Predicts ``na`` anchors x ``(4 box + 1 objectness + nc classes)`` at every cell of each level.

    Inputs: one map ``(B, ch[i], H / stride[i], W / stride[i])`` per level. In eval mode returns
    ``(B, N, 5 + nc)`` with ``N = sum_i na * H_i * W_i`` rows ordered level, anchor, row, column:
    ``[x_center, y_center, w, h]`` in input pixels, then sigmoid objectness and sigmoid class probabilities.
    In training mode returns the raw logits per level, ``(B, na, H_i, W_i, 5 + nc)``. With ``decode=False`` in
    eval mode (inference backends, the ONNX export) returns each level's convolution output
    ``(B, na * (5 + nc), H_i, W_i)`` as it is, for :mod:`app.detect.decode` to decode the rows it needs.

    anchors: ``(nl, na, 2)`` buffer of anchor (w, h) in input pixels.
    """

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
        self._grids: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}

    def forward(self, xs: list[torch.Tensor], decode: bool = True) -> torch.Tensor | list[torch.Tensor]:
        maps = [self._conv(i, x) for i, x in enumerate(xs)]
        if not (decode or self.training):
            return maps
        outputs = []
        for i, y in enumerate(maps):
            b, _, ny, nx = y.shape
            y = y.view(b, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2)
            if self.training:
                outputs.append(y)
                continue
            grid, anchor_wh = self._grid(i, ny, nx, y.dtype, y.device)
            y = y.sigmoid()
            xy, wh, scores = y.split((2, 2, self.no - 4), dim=4)
            xy = (xy * 2 + grid) * self.strides[i]  # eq. of YOLOv5: cell offset in (-0.5, 1.5)
            wh = (wh * 2) ** 2 * anchor_wh  # up to 4x the anchor
            outputs.append(torch.cat((xy, wh, scores), 4).view(b, -1, self.no))
        return outputs if self.training else torch.cat(outputs, 1)

    def _conv(self, i: int, x: torch.Tensor) -> torch.Tensor:
        x = x.to(self.m[i].weight.dtype)  # a bfloat16/float16 network feeds a float32 head
        fast = self.fast_convs is not None and x.device.type == "cpu" and not torch.jit.is_tracing()
        return (self.fast_convs[i] if fast else self.m[i])(x)

    def _grid(self, i: int, ny, nx, dtype, device) -> tuple[torch.Tensor, torch.Tensor]:
        """Cell corner offsets minus 0.5, ``(1, 1, ny, nx, 2)``, and anchor sizes ``(1, na, 1, 1, 2)``."""
        key = (i, ny, nx, dtype, device)
        if key in self._grids:
            return self._grids[key]
        ys = torch.arange(ny, device=device, dtype=dtype)
        xs = torch.arange(nx, device=device, dtype=dtype)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        grid = torch.stack((gx, gy), 2).view(1, 1, ny, nx, 2) - 0.5
        anchor_wh = self.anchors[i].to(dtype).view(1, self.na, 1, 1, 2)
        self._grids[key] = (grid, anchor_wh)
        return grid, anchor_wh

    def _apply(self, fn, *args, **kwargs):  # moving or casting the module invalidates cached grids
        self._grids = {}
        return super()._apply(fn, *args, **kwargs)
