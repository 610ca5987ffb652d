"""Detection boxes -> a batch of fixed-size network inputs, the one image step every embedder shares.

:func:`cut_crops` cuts and resizes all boxes of a frame in one call; :func:`crops_to_tensor` turns the
(N, h, w, 3) uint8 BGR batch into the normalised (N, 3, h, w) float RGB input of one forward pass.

Why a per-box ``cv2.resize`` loop and not a vectorised torch sampler: measured on this project's shared CPU
runner (1920x1080 frame, 64x128 crops, one thread), the loop takes 0.04 / 0.2 / 1.0 ms for 1 / 8 / 32 boxes,
a vectorised numpy bilinear gather of the same pixels 0.5 / 7 / 20 ms, and one ``grid_sample`` call over the
full frame tensor 1.8 / 2.0 / 3.5 ms (most of it converting the whole frame to float). Either way it is small
next to the network forward; ``tests/benchmarks/reid_cost.py`` repeats the comparison.
"""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np
import torch

IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)
"""RGB channel statistics the inputs are normalised with (our nets and OSNet alike)."""


def rgb_triple(values: Iterable[float]) -> tuple[float, float, float]:
    """Per-channel values (R, G, B) as three floats; ValueError unless there are exactly three."""
    r, g, b = (float(v) for v in values)
    return r, g, b


def clip_boxes(xyxy: np.ndarray, image_hw: tuple[int, int]) -> np.ndarray:
    """(N, 4) float boxes -> (N, 4) int boxes rounded to pixels, clipped to the image, at least 1 x 1."""
    height, width = image_hw
    boxes = np.rint(np.asarray(xyxy, np.float64).reshape(-1, 4)).astype(np.int64)
    x1 = np.clip(boxes[:, 0], 0, width - 1)
    y1 = np.clip(boxes[:, 1], 0, height - 1)
    x2 = np.clip(boxes[:, 2], x1 + 1, width)
    y2 = np.clip(boxes[:, 3], y1 + 1, height)
    return np.stack([x1, y1, x2, y2], axis=1)


def cut_crops(image: np.ndarray, xyxy: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """The N boxes of one frame as an (N, h, w, 3) uint8 batch, each box resized bilinearly to ``out_hw``.

    image: (H, W, 3) uint8. xyxy: (N, 4) source pixels; boxes are rounded to whole pixels and clipped to the
    image (a box outside it becomes a 1-pixel sliver of its edge). out_hw: (h, w), e.g. (64, 128).
    """
    height, width = out_hw
    boxes = clip_boxes(xyxy, image.shape[:2])
    batch = np.empty((len(boxes), height, width, 3), np.uint8)
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        cv2.resize(image[y1:y2, x1:x2], (width, height), dst=batch[i], interpolation=cv2.INTER_LINEAR)
    return batch


def crops_to_tensor(
    crops: np.ndarray | torch.Tensor,
    mean: tuple[float, float, float] = IMAGENET_MEAN,
    std: tuple[float, float, float] = IMAGENET_STD,
    memory_format: torch.memory_format = torch.contiguous_format,
) -> torch.Tensor:
    """(N, h, w, 3) uint8 BGR crops -> (N, 3, h, w) float32 RGB, ``(x / 255 - mean) / std``.

    memory_format: ``torch.channels_last`` keeps the crops' own pixel-interleaved layout (one copy fewer).
    """
    batch = torch.as_tensor(crops)
    rgb = batch.flip(-1).permute(0, 3, 1, 2).float()
    mean_t = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1) * 255.0
    std_t = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1) * 255.0
    return ((rgb - mean_t) / std_t).contiguous(memory_format=memory_format)
