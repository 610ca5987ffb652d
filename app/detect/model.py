"""The detector network, assembled row by row from a declarative layer table (:mod:`app.detect.architectures`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn

from app.detect.aifi import AIFI
from app.detect.architectures import Architecture, Layer, get_architecture
from app.detect.blocks import C3, SPPF, Concat, Conv, Upsample
from app.detect.head import Detect


def scale_channels(channels: int, width_multiple: float) -> int:
    """Channels times the width multiple, rounded up to a multiple of 8."""
    return int(math.ceil(channels * width_multiple / 8) * 8)


def scale_repeats(repeats: int, depth_multiple: float) -> int:
    return max(round(repeats * depth_multiple), 1) if repeats > 1 else repeats


BlockBuilder = Callable[[Layer, list[int], int, Architecture], tuple[nn.Module, int]]
"""(row, input channels of each source, scaled repeats, architecture) -> (module, output channels)."""


def _conv(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    c_out = scale_channels(row.args[0], arch.width_multiple)
    return _repeat(lambda: Conv(c_in[0], c_out, *row.args[1:]), n), c_out


def _c3(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    c_out = scale_channels(row.args[0], arch.width_multiple)
    return C3(c_in[0], c_out, n, *row.args[1:]), c_out  # C3 repeats its Bottlenecks inside


def _sppf(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    c_out = scale_channels(row.args[0], arch.width_multiple)
    return SPPF(c_in[0], c_out, *row.args[1:]), c_out


def _aifi(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    channels, hidden, heads = row.args
    c_out = scale_channels(channels, arch.width_multiple)
    if c_out != c_in[0]:
        raise ValueError(f"AIFI keeps its channels: {c_in[0]} in, {c_out} asked for out")
    return AIFI(c_out, scale_channels(hidden, arch.width_multiple), heads), c_out


def _upsample(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    return Upsample(*row.args), c_in[0]


def _concat(row: Layer, c_in: list[int], n: int, arch: Architecture) -> tuple[nn.Module, int]:
    return Concat(*row.args), sum(c_in)


def _repeat(make: Callable[[], nn.Module], n: int) -> nn.Module:
    return make() if n == 1 else nn.Sequential(*(make() for _ in range(n)))


BLOCKS: dict[str, BlockBuilder] = {
    "Conv": _conv,
    "C3": _c3,
    "SPPF": _sppf,
    "AIFI": _aifi,
    "Upsample": _upsample,
    "Concat": _concat,
}


def _stride_factor(row: Layer) -> float:
    """How a row changes the output stride (Conv by its stride, Upsample by 1 / its factor)."""
    if row.block == "Conv":
        return row.args[2] if len(row.args) > 2 else 1
    if row.block == "Upsample":
        return 1 / row.args[0]
    return 1


class YoloV5(nn.Module):
    """YOLOv5 (any size, optionally with AIFI) built from ``architecture.layers``.

    ``forward(images)``: ``(B, 3, H, W)`` float RGB in [0, 1], H and W multiples of 32 -> the Detect head's raw
    map of each level (see :class:`Detect`) in eval mode.
    """

    def __init__(self, architecture: Architecture | str, nc: int) -> None:
        super().__init__()
        arch = get_architecture(architecture) if isinstance(architecture, str) else architecture
        self.architecture = arch
        self.nc = nc
        self.layers = nn.ModuleList()
        self.sources: list[int | tuple[int, ...]] = []
        channels: list[int] = []  # output channels of each built layer
        strides: list[float] = []
        for i, row in enumerate(arch.layers):
            sources = (row.source,) if isinstance(row.source, int) else row.source
            sources = tuple(i + s if s < 0 else s for s in sources)
            c_in = [channels[s] if s >= 0 else 3 for s in sources]
            stride_in = strides[sources[0]] if sources[0] >= 0 else 1
            module: nn.Module
            if row.block == "Detect":
                level_strides = [int(strides[s]) for s in sources]
                anchors = [[a * 1.0 for a in level] for level in arch.anchors]
                module, c_out = Detect(nc, anchors, c_in, level_strides), 0
            else:
                module, c_out = BLOCKS[row.block](row, c_in, scale_repeats(row.repeats, arch.depth_multiple), arch)
            self.layers.append(module)
            self.sources.append(row.source)
            channels.append(c_out)
            strides.append(stride_in * _stride_factor(row))
        self.save = {s for src in self.sources if not isinstance(src, int) for s in src if s >= 0}
        self.max_stride = max(self.head.strides)

    @property
    def head(self) -> Detect:
        head = self.layers[-1]
        assert isinstance(head, Detect), "the architecture table ends in its Detect row"
        return head

    @property
    def name(self) -> str:
        return self.architecture.name

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        saved: dict[int, torch.Tensor] = {}  # the outputs later layers take (self.save), by layer index
        x = images
        last = len(self.layers) - 1
        for i in range(last):
            x = self.layers[i](self._inputs(x, self.sources[i], saved))
            if i in self.save:
                saved[i] = x
        return self.head(self._inputs(x, self.sources[last], saved))

    @staticmethod
    def _inputs(
        x: torch.Tensor, source: int | tuple[int, ...], saved: dict[int, torch.Tensor]
    ) -> torch.Tensor | list[torch.Tensor]:
        """A layer's input: the previous output (-1), a saved one, or the list of them a Concat or Detect takes."""
        if not isinstance(source, int):
            return [x if s == -1 else saved[s] for s in source]
        return x if source == -1 else saved[source]

    def fuse(self) -> YoloV5:
        """Fold every BatchNorm into its convolution (for inference; the model stays in eval mode)."""
        self.eval()
        for module in self.modules():
            if isinstance(module, Conv):
                module.fuse()
        return self

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


def build_model(architecture: str, nc: int) -> YoloV5:
    """A freshly initialised model (YOLOv5's BatchNorm settings; eval mode is up to the caller)."""
    return YoloV5(architecture, nc)
