"""Declarative layer tables of the detectors: YOLOv5 v7.0 and its AIFI variant (paper section 3.2, Figure 6).

A table is a tuple of :class:`Layer` rows read top to bottom; row ``i`` is layer ``i`` of the network. Channel
counts and repeats are written for the full-width, full-depth network and scaled by each size's width and depth
multipliers when the model is built (:mod:`app.detect.model`). The AIFI variant is the YOLOv5 table with row 9
changed; nothing else differs.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Layer:
    """One row: ``source`` (-1 = previous layer, or a tuple of layer indices), ``repeats``, block name, args."""

    source: int | tuple[int, ...]
    repeats: int
    block: str
    args: tuple = ()


YOLOV5_LAYERS: tuple[Layer, ...] = (
    # backbone (CSP-Darknet53)                      output stride
    Layer(-1, 1, "Conv", (64, 6, 2, 2)),  # 0         P1/2
    Layer(-1, 1, "Conv", (128, 3, 2)),  # 1           P2/4
    Layer(-1, 3, "C3", (128,)),  # 2
    Layer(-1, 1, "Conv", (256, 3, 2)),  # 3           P3/8
    Layer(-1, 6, "C3", (256,)),  # 4
    Layer(-1, 1, "Conv", (512, 3, 2)),  # 5           P4/16
    Layer(-1, 9, "C3", (512,)),  # 6
    Layer(-1, 1, "Conv", (1024, 3, 2)),  # 7          P5/32
    Layer(-1, 3, "C3", (1024,)),  # 8
    Layer(-1, 1, "SPPF", (1024, 5)),  # 9
    # neck (FPN top-down, then PAN bottom-up)
    Layer(-1, 1, "Conv", (512, 1, 1)),  # 10
    Layer(-1, 1, "Upsample", (2,)),  # 11
    Layer((-1, 6), 1, "Concat", (1,)),  # 12        cat backbone P4
    Layer(-1, 3, "C3", (512, False)),  # 13
    Layer(-1, 1, "Conv", (256, 1, 1)),  # 14
    Layer(-1, 1, "Upsample", (2,)),  # 15
    Layer((-1, 4), 1, "Concat", (1,)),  # 16        cat backbone P3
    Layer(-1, 3, "C3", (256, False)),  # 17         P3/8 out
    Layer(-1, 1, "Conv", (256, 3, 2)),  # 18
    Layer((-1, 14), 1, "Concat", (1,)),  # 19       cat head P4
    Layer(-1, 3, "C3", (512, False)),  # 20         P4/16 out
    Layer(-1, 1, "Conv", (512, 3, 2)),  # 21
    Layer((-1, 10), 1, "Concat", (1,)),  # 22       cat head P5
    Layer(-1, 3, "C3", (1024, False)),  # 23        P5/32 out
    # head
    Layer((17, 20, 23), 1, "Detect", ()),  # 24
)

AIFI_ROW = 9
YOLOV5_AIFI_LAYERS: tuple[Layer, ...] = (
    *YOLOV5_LAYERS[:AIFI_ROW],
    Layer(-1, 1, "AIFI", (1024, 2048, 8)),  # 9: channels, FFN hidden, heads (SPPF -> AIFI, paper Figure 6)
    *YOLOV5_LAYERS[AIFI_ROW + 1 :],
)

COCO_ANCHORS: tuple[tuple[int, ...], ...] = (
    (10, 13, 16, 30, 33, 23),  # P3/8, (w, h) pairs in input pixels
    (30, 61, 62, 45, 59, 119),  # P4/16
    (116, 90, 156, 198, 373, 326),  # P5/32
)

SIZES: dict[str, tuple[float, float]] = {
    "n": (0.33, 0.25),  # (depth multiple, width multiple)
    "s": (0.33, 0.50),
    "m": (0.67, 0.75),
    "l": (1.0, 1.0),
    "x": (1.33, 1.25),
}


@dataclass(frozen=True)
class Architecture:
    name: str
    depth_multiple: float
    width_multiple: float
    layers: tuple[Layer, ...]
    anchors: tuple[tuple[int, ...], ...] = COCO_ANCHORS


ARCHITECTURES: dict[str, Architecture] = {
    **{f"yolov5{s}": Architecture(f"yolov5{s}", d, w, YOLOV5_LAYERS) for s, (d, w) in SIZES.items()},
    **{f"yolov5{s}-aifi": Architecture(f"yolov5{s}-aifi", d, w, YOLOV5_AIFI_LAYERS) for s, (d, w) in SIZES.items()},
}


def get_architecture(name: str) -> Architecture:
    """The architecture called ``name`` (``yolov5n``, ``yolov5s-aifi``, ...); KeyError lists the known names."""
    try:
        return ARCHITECTURES[name]
    except KeyError:
        raise KeyError(f"unknown architecture {name!r}; known: {', '.join(ARCHITECTURES)}") from None
