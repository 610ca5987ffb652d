"""Convolutional building blocks of YOLOv5 v7.0: Conv-BN-SiLU, Bottleneck, C3, SPPF, Concat.

Every block maps ``(B, C_in, H, W)`` float tensors to ``(B, C_out, H', W')``. Submodule names follow the
YOLOv5 parameter names (``conv``, ``bn``, ``cv1``, ``m``...) so official checkpoints map onto them one to one.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

BN_EPS = 1e-3
"""YOLOv5 sets BatchNorm eps to 1e-3 and momentum to 0.03 for every layer."""
BN_MOMENTUM = 0.03


def _pair(value: tuple[int, ...]) -> tuple[int, int]:
    """A Conv2d's (height, width) setting: torch types its attributes as tuples of any length."""
    height, width = value
    return height, width


class Conv(nn.Module):
    """Conv2d (no bias, 'same' padding for odd kernels) -> BatchNorm2d -> SiLU.

    ``(B, c_in, H, W) -> (B, c_out, ceil(H / stride), ceil(W / stride))``. After :meth:`fuse` the BatchNorm is
    folded into the convolution (which gains a bias) and ``bn`` becomes an identity.
    """

    def __init__(self, c_in: int, c_out: int, kernel: int = 1, stride: int = 1, padding: int | None = None) -> None:
        super().__init__()
        padding = kernel // 2 if padding is None else padding
        self.conv = nn.Conv2d(c_in, c_out, kernel, stride, padding, bias=False)
        self.bn: nn.Module = nn.BatchNorm2d(c_out, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.act = nn.SiLU(inplace=True)
        self.fast_forward: Callable[[torch.Tensor], torch.Tensor] | None = None
        """Set by :func:`app.detect.onednn.use_onednn` for CPU inference: conv and SiLU in one kernel."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        fast = self.fast_forward
        if fast is not None and x.device.type == "cpu" and x.dtype == torch.float32 and not torch.jit.is_tracing():
            return fast(x)
        return self.act(self.bn(self.conv(x)))

    @torch.no_grad()
    def fuse(self) -> None:
        """Fold the BatchNorm (eval statistics) into the convolution weights and bias."""
        if not isinstance(self.bn, nn.BatchNorm2d):
            return
        bn, conv = self.bn, self.conv
        mean, var = bn.running_mean, bn.running_var
        assert mean is not None and var is not None, "BatchNorm2d built with track_running_stats keeps them"
        # Same operation order as the reference implementation, so fused float32 weights agree bit for bit.
        scale = bn.weight.div(torch.sqrt(bn.eps + var))
        bias = bn.bias - bn.weight.mul(mean).div(torch.sqrt(var + bn.eps))
        if conv.bias is not None:
            bias = bias + scale * conv.bias
        padding = conv.padding if isinstance(conv.padding, str) else _pair(conv.padding)
        fused = nn.Conv2d(
            conv.in_channels,
            conv.out_channels,
            _pair(conv.kernel_size),
            _pair(conv.stride),
            padding,
            _pair(conv.dilation),
            conv.groups,
            bias=True,
        ).to(conv.weight.device, conv.weight.dtype)
        fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        assert fused.bias is not None  # built with bias=True
        fused.bias.copy_(bias)
        self.conv = fused
        self.bn = nn.Identity()


class Bottleneck(nn.Module):
    """1x1 Conv -> 3x3 Conv, plus the input when ``shortcut`` and the channels agree. ``(B, c, H, W)`` in and out."""

    def __init__(self, c_in: int, c_out: int, shortcut: bool = True, expansion: float = 1.0) -> None:
        super().__init__()
        hidden = int(c_out * expansion)
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(hidden, c_out, 3)
        self.add = shortcut and c_in == c_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    """CSP bottleneck with 3 convolutions: ``cv3(cat(m(cv1(x)), cv2(x)))``, ``n`` Bottlenecks in ``m``.

    ``(B, c_in, H, W) -> (B, c_out, H, W)``.
    """

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True, expansion: float = 0.5) -> None:
        super().__init__()
        hidden = int(c_out * expansion)
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(c_in, hidden, 1)
        self.cv3 = Conv(2 * hidden, c_out, 1)
        self.m = nn.Sequential(*(Bottleneck(hidden, hidden, shortcut, 1.0) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained ``k x k`` max-pools concatenated with their input.

    ``(B, c_in, H, W) -> (B, c_out, H, W)``.
    """

    def __init__(self, c_in: int, c_out: int, kernel: int = 5) -> None:
        super().__init__()
        hidden = c_in // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(hidden * 4, c_out, 1)
        self.m = nn.MaxPool2d(kernel_size=kernel, stride=1, padding=kernel // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        y1 = self.m(x)
        y2 = self.m(y1)
        return self.cv2(torch.cat((x, y1, y2, self.m(y2)), 1))


class Concat(nn.Module):
    """Concatenate a list of ``(B, C_i, H, W)`` maps along channels -> ``(B, sum C_i, H, W)``."""

    def __init__(self, dim: int = 1) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, xs: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(xs, self.dim)


class Upsample(nn.Module):
    """Nearest-neighbour upsampling by an integer factor: ``(B, C, H, W) -> (B, C, s*H, s*W)``."""

    def __init__(self, scale: int = 2) -> None:
        super().__init__()
        self.scale = scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.interpolate(x, scale_factor=float(self.scale), mode="nearest")
