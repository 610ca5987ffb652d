"""Boxes from the Detect head's raw maps, in numpy: the rows a detection can come from, or every row.

    geometry = HeadGeometry.of(model.head)
    rows = candidate_rows(maps, geometry, 0.25)   # per image (K_i, 5 + nc): boxes in input pixels, probabilities

A backend returns each pyramid level's raw 1x1-convolution output ``(B, na * (5 + nc), ny, nx)``, in any memory
layout (torch's channels-last maps are strided views). Decoding all 15,120 rows of a 384x640 input inside the
graph (sigmoid over 85 channels, the box equations, the permute to rows) took ONNX Runtime 24.9 ms per frame
where the graph without it takes 22.4 ms (its profile, 2-core AVX2 CPU, batches of 8). :func:`candidate_rows`
takes the sigmoid of the objectness channel alone and decodes the few hundred cells above the confidence
threshold, the only rows that can become detections (confidence = objectness x class probability).
:func:`decode_all` gives every row, ``(B, N, 5 + nc)``, as the reference YOLOv5's eval output does, for the
raw-output comparisons with it.

Rows are ordered level, anchor, row, column within each image, as in YOLOv5's output, so NMS sees the same order
either way; the arithmetic is float32, in YOLOv5's order of operations.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import expit

if TYPE_CHECKING:  # decoding runs without torch (the ONNX Runtime path); only HeadGeometry.of reads a module
    from app.detect.head import Detect


@dataclass(frozen=True)
class HeadGeometry:
    """What decoding needs from the head: ``anchors`` ``(nl, na, 2)`` float32 (w, h) in input pixels, the
    levels' ``strides`` and the number of classes ``nc``."""

    anchors: np.ndarray
    strides: tuple[int, ...]
    nc: int

    @property
    def na(self) -> int:
        return self.anchors.shape[1]

    @property
    def no(self) -> int:
        """Channels per anchor: 4 box + 1 objectness + nc classes."""
        return 5 + self.nc

    @classmethod
    def of(cls, head: Detect) -> HeadGeometry:
        """The geometry of an :class:`app.detect.head.Detect` module."""
        return cls(head.anchors.detach().float().cpu().numpy(), tuple(head.strides), head.nc)

    def to_metadata(self) -> dict[str, str]:
        """String properties for an exported graph (read back by :meth:`from_metadata`)."""
        return {"anchors": json.dumps(self.anchors.tolist()), "strides": json.dumps(list(self.strides)),
                "nc": str(self.nc)}  # fmt: skip

    @classmethod
    def from_metadata(cls, metadata: dict[str, str]) -> HeadGeometry:
        """KeyError when the graph carries no head geometry (an export from before the graph gave raw maps)."""
        anchors = np.asarray(json.loads(metadata["anchors"]), np.float32)
        return cls(anchors, tuple(json.loads(metadata["strides"])), int(metadata["nc"]))


def candidate_rows(maps: list[np.ndarray], geometry: HeadGeometry, conf_threshold: float) -> list[np.ndarray]:
    """Per image, the decoded rows ``(K_i, 5 + nc)`` float32 whose sigmoid objectness exceeds ``conf_threshold``
    (a row at or below it can never pass: confidence = objectness x class)."""
    batch = maps[0].shape[0]
    per_image: list[list[np.ndarray]] = [[] for _ in range(batch)]
    for level, logits in enumerate(_per_anchor(maps, geometry)):
        image, anchor, y, x = np.nonzero(expit(logits[:, :, 4]) > conf_threshold)
        rows = _decode(logits[image, anchor, :, y, x], geometry, level, anchor, y, x)
        bounds = np.searchsorted(image, np.arange(batch + 1))
        for i in range(batch):
            per_image[i].append(rows[bounds[i] : bounds[i + 1]])
    return [np.concatenate(rows) for rows in per_image]


def decode_all(maps: list[np.ndarray], geometry: HeadGeometry) -> np.ndarray:
    """Every row, ``(B, N, 5 + nc)`` float32 with ``N = sum na * ny * nx``: YOLOv5's eval output."""
    levels = []
    for level, logits in enumerate(_per_anchor(maps, geometry)):
        batch, na, no, ny, nx = logits.shape
        anchor, y, x = (index.ravel() for index in np.indices((na, ny, nx)))
        rows = logits.transpose(0, 1, 3, 4, 2).reshape(batch * na * ny * nx, no)
        tiled = (np.tile(index, batch) for index in (anchor, y, x))
        levels.append(_decode(rows, geometry, level, *tiled).reshape(batch, na * ny * nx, no))
    return np.concatenate(levels, 1)


def _per_anchor(maps: list[np.ndarray], geometry: HeadGeometry) -> list[np.ndarray]:
    """Each level's map as ``(B, na, no, ny, nx)``: splitting the channel axis is a view in any layout."""
    if len(maps) != len(geometry.strides):
        raise ValueError(f"{len(maps)} head maps for {len(geometry.strides)} levels")
    return [m.reshape(m.shape[0], geometry.na, geometry.no, *m.shape[2:]) for m in maps]


def _decode(
    logits: np.ndarray, geometry: HeadGeometry, level: int, anchor: np.ndarray, y: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """Rows ``(K, 5 + nc)`` of logits at cells (``anchor``, ``y``, ``x``) of ``level`` -> boxes in input pixels
    and probabilities, by YOLOv5's equations: cell offset in (-0.5, 1.5), size up to 4x the anchor."""
    rows = expit(logits.astype(np.float32, copy=False))
    stride = geometry.strides[level]
    rows[:, 0] = (rows[:, 0] * 2 + (x - 0.5).astype(np.float32)) * stride
    rows[:, 1] = (rows[:, 1] * 2 + (y - 0.5).astype(np.float32)) * stride
    rows[:, 2:4] = (rows[:, 2:4] * 2) ** 2 * geometry.anchors[level][anchor]
    return rows
