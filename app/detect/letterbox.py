"""Letterbox: resize keeping the aspect ratio and pad with grey to a network input shape, and map boxes back.

Matches the reference YOLOv5 preprocessing: the long side is scaled to ``img_size`` (up or down), the image is
resized with bilinear interpolation, then padded with 114 evenly on both sides, either to the smallest multiple
of the stride (``rect``, the default for video) or to the full ``img_size`` square.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

PAD_VALUE = 114
MIN_SAVING = 0.1
"""A detection region must leave out at least this share of the frame to be used (:meth:`Region.around`)."""


@dataclass(frozen=True)
class Region:
    """A rectangle of an image as fractions of its width and height: ``0 <= x0 < x1 <= 1``, ``0 <= y0 < y1 <= 1``."""

    x0: float
    y0: float
    x1: float
    y1: float

    def __post_init__(self) -> None:
        if not (0 <= self.x0 < self.x1 <= 1 and 0 <= self.y0 < self.y1 <= 1):
            raise ValueError(f"not a region inside the image: {self}")

    @property
    def area(self) -> float:
        """The share of the image it covers, in (0, 1]."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.x0, self.y0, self.x1, self.y1)

    @classmethod
    def around(cls, points: np.ndarray, frame_size: tuple[int, int], margin: float) -> Region | None:
        """The bounding box of ``points`` ``(K, 2)`` (x, y pixels of a ``frame_size`` (width, height) frame)
        grown by ``margin`` times the frame's shorter side on every side and clipped to the frame; None when
        that leaves less than :data:`MIN_SAVING` of the frame out (not worth a smaller input)."""
        width, height = frame_size
        points = np.asarray(points, np.float64).reshape(-1, 2)
        if len(points) == 0:
            return None
        grow = margin * min(width, height)
        x0, y0 = np.clip(points.min(0) - grow, 0, None) / (width, height)
        x1, y1 = np.clip(points.max(0) + grow, None, (width, height)) / (width, height)
        if x1 <= x0 or y1 <= y0:
            return None
        region = cls(float(x0), float(y0), float(x1), float(y1))
        return None if region.area > 1 - MIN_SAVING else region


@dataclass(frozen=True)
class InputWindow:
    """Rows ``top:bottom`` and columns ``left:right`` of a letterboxed network input (input pixels)."""

    top: int
    bottom: int
    left: int
    right: int

    def crop(self, letterboxed: np.ndarray) -> np.ndarray:
        """``(H, W, 3)`` letterboxed input -> ``(bottom - top, right - left, 3)`` view."""
        return letterboxed[self.top : self.bottom, self.left : self.right]

    def to_input(self, xyxy: np.ndarray) -> np.ndarray:
        """``(N, 4)`` boxes in window pixels -> the same boxes in pixels of the whole input (a new array)."""
        return np.asarray(xyxy, np.float32) + np.array([self.left, self.top, self.left, self.top], np.float32)


@dataclass(frozen=True)
class Letterbox:
    """How one source image maps into the network input: ``input_xy = source_xy * ratio + (pad_left, pad_top)``.

    source_shape / input_shape: (height, width) in pixels.
    """

    source_shape: tuple[int, int]
    input_shape: tuple[int, int]
    ratio: float
    pad_left: int
    pad_top: int
    resized_shape: tuple[int, int]

    @classmethod
    def fit(cls, source_shape: tuple[int, int], img_size: int = 640, stride: int = 32, rect: bool = True) -> Letterbox:
        """The letterbox of a ``(height, width)`` image into ``img_size`` (rect: minimal multiple of ``stride``)."""
        h, w = source_shape
        ratio = min(img_size / h, img_size / w)
        new_w, new_h = int(round(w * ratio)), int(round(h * ratio))
        pad_w, pad_h = img_size - new_w, img_size - new_h
        if rect:
            pad_w, pad_h = pad_w % stride, pad_h % stride
        left, top = int(round(pad_w / 2 - 0.1)), int(round(pad_h / 2 - 0.1))
        return cls((h, w), (new_h + pad_h, new_w + pad_w), ratio, left, top, (new_h, new_w))

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``(H, W, 3)`` uint8 source -> ``input_shape + (3,)`` uint8, same channel order."""
        if image.shape[:2] != self.source_shape:
            raise ValueError(f"image of shape {image.shape[:2]} given to a letterbox for {self.source_shape}")
        new_h, new_w = self.resized_shape
        if (new_h, new_w) != self.source_shape:
            image = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
        bottom = self.input_shape[0] - new_h - self.pad_top
        right = self.input_shape[1] - new_w - self.pad_left
        return cv2.copyMakeBorder(
            image, self.pad_top, bottom, self.pad_left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3
        )

    def window(self, region: Region | None, stride: int) -> InputWindow:
        """The part of the input that holds ``region`` of the source, widened outwards to multiples of ``stride``
        (so every level's grid cells are those of the whole input) and kept inside the input; the whole input
        for None."""
        height, width = self.input_shape
        if region is None:
            return InputWindow(0, height, 0, width)
        h, w = self.source_shape

        def snapped(lo: float, hi: float, pad: int, size: int) -> tuple[int, int]:
            start = int(np.floor((lo * self.ratio + pad) / stride)) * stride
            end = int(np.ceil((hi * self.ratio + pad) / stride)) * stride
            return max(0, start), min(size, end)

        top, bottom = snapped(region.y0 * h, region.y1 * h, self.pad_top, height)
        left, right = snapped(region.x0 * w, region.x1 * w, self.pad_left, width)
        return InputWindow(top, bottom, left, right)

    def boxes_to_source(self, xyxy: np.ndarray) -> np.ndarray:
        """``(N, 4)`` boxes in input pixels -> source pixels, clipped to the image. Returns a new float32 array."""
        out = np.asarray(xyxy, np.float32).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_left) / self.ratio
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_top) / self.ratio
        h, w = self.source_shape
        out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
        out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
        return out
