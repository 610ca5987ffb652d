"""CPU fast path of the torch backend: each folded Conv-SiLU runs as one oneDNN primitive with pre-reordered weights.

Eager PyTorch runs a convolution, then SiLU as a second pass over its output, and reorders the weights to
oneDNN's blocked layout on every call. ``torch.ops.mkldnn._convolution_pointwise`` (the kernel inductor uses
for the same fusion) applies SiLU inside the convolution, and ``mkldnn_reorder_conv2d_weight`` does the weight
reorder once per input shape. Outputs equal the plain path to float32 rounding. Used only for CPU inference after
BatchNorm folding; tracing (ONNX export) and other devices take the plain path.
"""

from __future__ import annotations

import torch
from torch import nn

from app.detect.blocks import Conv
from app.detect.head import Detect


def onednn_available() -> bool:
    return torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_convolution_pointwise")


class OneDnnConv:
    """``attr(conv(x))`` for a bias-carrying ``nn.Conv2d`` as one primitive; attr ``swish`` (SiLU) or ``none``.

    Called with ``(B, C_in, H, W)`` float32 CPU tensors (channels-last or not) -> ``(B, C_out, H', W')``. The
    weight layout oneDNN picks depends on the input shape, so weights are reordered once per input shape
    (a video keeps one shape; at most :attr:`max_shapes` are kept).
    """

    max_shapes = 4

    def __init__(self, conv: nn.Conv2d, attr: str) -> None:
        self.padding, self.stride = list(conv.padding), list(conv.stride)
        self.dilation, self.groups = list(conv.dilation), conv.groups
        self.attr = attr
        self.bias = None if conv.bias is None else conv.bias.detach()
        self.weight = conv.weight.detach()
        self._packed: dict[tuple[int, ...], torch.Tensor] = {}

    def packed_weight(self, shape: tuple[int, ...]) -> torch.Tensor:
        if shape not in self._packed:
            if len(self._packed) >= self.max_shapes:
                self._packed.pop(next(iter(self._packed)))
            # torch's stub of this op leaves out its last argument, input_size (native_functions.yaml has it)
            self._packed[shape] = torch._C._nn.mkldnn_reorder_conv2d_weight(  # type: ignore[call-arg]
                self.weight.to_mkldnn(), self.padding, self.stride, self.dilation, self.groups, list(shape)
            )
        return self._packed[shape]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        weight = self.packed_weight(tuple(x.shape))
        return torch.ops.mkldnn._convolution_pointwise(
            x, weight, self.bias, self.padding, self.stride, self.dilation, self.groups, self.attr, [None], ""
        )


def use_onednn(model: nn.Module) -> int:
    """Switch every folded :class:`Conv` of ``model`` to :class:`OneDnnConv` (sets ``Conv.fast_forward``), and
    the Detect convolutions (sets ``Detect.fast_convs``).

    Returns how many were switched (0 where this torch has no oneDNN).
    """
    if not onednn_available():
        return 0
    switched = 0
    for block in model.modules():
        if isinstance(block, Conv) and isinstance(block.bn, nn.Identity) and isinstance(block.act, nn.SiLU):
            block.fast_forward = OneDnnConv(block.conv, "swish")
            switched += 1
        elif isinstance(block, Detect):
            block.fast_convs = [OneDnnConv(conv, "none") for conv in block.level_convs()]
            switched += len(block.m)
    return switched
