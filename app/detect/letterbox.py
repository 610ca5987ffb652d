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

    def boxes_to_source(self, xyxy: np.ndarray) -> np.ndarray:
        """``(N, 4)`` boxes in input pixels -> source pixels, clipped to the image. Returns a new float32 array."""
        out = np.asarray(xyxy, np.float32).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_left) / self.ratio
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_top) / self.ratio
        h, w = self.source_shape
        out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
        out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
        return out
