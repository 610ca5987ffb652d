"""Training augmentation of YOLOv5: mosaic of four images, random scale and translation, HSV jitter, left-right flip.

All functions take and return ``(H, W, 3)`` uint8 BGR images with ``(N, 4)`` float32 xyxy pixel boxes and
``(N,)`` int64 class ids, and draw their randomness from a ``numpy.random.Generator``. Default strengths are
YOLOv5's ``hyp.scratch-low.yaml`` (hsv 0.015 / 0.7 / 0.4, translate 0.1, scale 0.5, fliplr 0.5, mosaic 1.0).

:class:`TrainingImages` turns a :class:`~app.train.datasets.YoloDataset` into square network inputs with
targets; its randomness is a function of (seed, epoch, index), so a resumed run sees the same images.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from app.config import AugmentConfig
from app.detect.letterbox import PAD_VALUE, Letterbox
from app.train.datasets import Sample, YoloDataset


def augment_hsv(image: np.ndarray, gains: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray:
    """Scale hue, saturation and value by random factors in ``1 +- gain`` (hue wraps around); a new image."""
    factors = rng.uniform(-1.0, 1.0, 3) * np.asarray(gains) + 1.0
    hue, sat, val = cv2.split(cv2.cvtColor(image, cv2.COLOR_BGR2HSV))
    x = np.arange(256, dtype=np.float64)
    lut_hue = ((x * factors[0]) % 180).astype(np.uint8)
    lut_sat = np.clip(x * factors[1], 0, 255).astype(np.uint8)
    lut_val = np.clip(x * factors[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_hue), cv2.LUT(sat, lut_sat), cv2.LUT(val, lut_val)))
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def flip_horizontal(image: np.ndarray, xyxy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror left-right: ``x -> W - x``."""
    w = image.shape[1]
    flipped = xyxy.copy()
    flipped[:, [0, 2]] = w - xyxy[:, [2, 0]]
    return np.ascontiguousarray(image[:, ::-1]), flipped


def resize_long_side(sample: Sample, size: int) -> Sample:
    """Scale so the long side is ``size`` pixels (YOLOv5's load_image), boxes with it."""
    h, w = sample.image.shape[:2]
    ratio = size / max(h, w)
    if ratio == 1:
        return sample
    image = cv2.resize(sample.image, (round(w * ratio), round(h * ratio)), interpolation=cv2.INTER_LINEAR)
    return Sample(image, sample.xyxy * ratio, sample.cls)


def mosaic(samples: list[Sample], size: int, rng: np.random.Generator) -> Sample:
    """Four images (long side ``size``) around a random centre of a ``2 size`` grey canvas.

    The centre falls in the middle half of the canvas; image 0 ends at it on the top left, 1 top right, 2 bottom
    left, 3 bottom right, each cut where it leaves the canvas. Returns the ``(2 size, 2 size)`` canvas.
    """
    canvas = np.full((2 * size, 2 * size, 3), PAD_VALUE, np.uint8)
    xc, yc = (int(v) for v in rng.uniform(size / 2, 3 * size / 2, 2))
    boxes, classes = [], []
    for k, sample in enumerate(samples):
        image = sample.image
        h, w = image.shape[:2]
        # Canvas rectangle the image lands in, before cutting to the canvas.
        x0 = xc - w if k in (0, 2) else xc
        y0 = yc - h if k in (0, 1) else yc
        cx0, cy0 = max(x0, 0), max(y0, 0)
        cx1, cy1 = min(x0 + w, 2 * size), min(y0 + h, 2 * size)
        canvas[cy0:cy1, cx0:cx1] = image[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
        boxes.append(sample.xyxy + np.array([x0, y0, x0, y0], np.float32))
        classes.append(sample.cls)
    xyxy = np.clip(np.concatenate(boxes), 0, 2 * size).astype(np.float32)
    inside = (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])  # boxes of cut-off parts go
    return Sample(canvas, xyxy[inside], np.concatenate(classes)[inside])


def random_scale_translate(
    sample: Sample,
    out_size: tuple[int, int],
    scale: float,
    translate: float,
    rng: np.random.Generator,
    min_area_kept: float = 0.1,
) -> Sample:
    """Zoom about the image centre by ``1 +- scale``, move the centre to ``(0.5 +- translate) * out_size``, cut
    to ``out_size`` (height, width) with grey fill. Boxes that lose more than ``1 - min_area_kept`` of their
    (zoomed) area, or end up under 2 px, are dropped."""
    h, w = sample.image.shape[:2]
    out_h, out_w = out_size
    zoom = rng.uniform(1.0 - scale, 1.0 + scale)
    tx = rng.uniform(0.5 - translate, 0.5 + translate) * out_w
    ty = rng.uniform(0.5 - translate, 0.5 + translate) * out_h
    matrix = np.array([[zoom, 0.0, tx - zoom * w / 2], [0.0, zoom, ty - zoom * h / 2]])
    image = cv2.warpAffine(sample.image, matrix, (out_w, out_h), flags=cv2.INTER_LINEAR, borderValue=(PAD_VALUE,) * 3)
    moved = sample.xyxy * zoom + np.array([matrix[0, 2], matrix[1, 2]] * 2, np.float32)
    clipped = np.clip(moved, 0, [out_w, out_h, out_w, out_h]).astype(np.float32)
    keep = box_candidates(moved, clipped, min_area_kept)
    return Sample(image, clipped[keep], sample.cls[keep])


def box_candidates(
    before: np.ndarray,
    after: np.ndarray,
    min_area_kept: float = 0.1,
    min_side_px: float = 2.0,
    max_aspect: float = 100.0,
) -> np.ndarray:
    """(N,) bool: boxes that keep at least ``min_area_kept`` of their area after cutting, stay at least
    ``min_side_px`` wide and high, and are not thinner than ``1 : max_aspect``."""
    w0, h0 = before[:, 2] - before[:, 0], before[:, 3] - before[:, 1]
    w1, h1 = after[:, 2] - after[:, 0], after[:, 3] - after[:, 1]
    aspect = np.maximum(w1 / (h1 + 1e-9), h1 / (w1 + 1e-9))
    kept_area = w1 * h1 / (w0 * h0 + 1e-9)
    return (w1 > min_side_px) & (h1 > min_side_px) & (kept_area > min_area_kept) & (aspect < max_aspect)


def letterbox_sample(sample: Sample, size: int) -> Sample:
    """Letterbox to a ``size x size`` square (no augmentation): what a non-mosaic training image starts from."""
    box = Letterbox.fit(sample.image.shape[:2], size, 32, rect=False)
    xyxy = sample.xyxy * box.ratio + np.array([box.pad_left, box.pad_top] * 2, np.float32)
    return Sample(box.apply(sample.image), xyxy.astype(np.float32), sample.cls)


class TrainingImages(torch.utils.data.Dataset):
    """Augmented square training inputs from a dataset.

    ``self[i]`` -> ``(image (3, size, size) uint8 RGB tensor, targets (N, 5) float32 [cls, cx, cy, w, h]``
    in input pixels). Call :meth:`set_epoch` before each epoch.
    """

    def __init__(self, dataset: YoloDataset, size: int, config: AugmentConfig = AugmentConfig(), seed: int = 0) -> None:
        self.dataset = dataset
        self.size = size
        self.config = config
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        rng = np.random.default_rng((self.seed, self.epoch, index))
        sample = self.augmented(index, rng)
        xyxy = sample.xyxy
        targets = np.column_stack([sample.cls, (xyxy[:, :2] + xyxy[:, 2:]) / 2, xyxy[:, 2:] - xyxy[:, :2]])
        image = torch.from_numpy(np.ascontiguousarray(sample.image[..., ::-1].transpose(2, 0, 1)))
        return image, torch.from_numpy(targets.astype(np.float32)).reshape(-1, 5)

    def augmented(self, index: int, rng: np.random.Generator) -> Sample:
        """One augmented ``(size, size)`` sample: mosaic or letterbox, scale/translate, HSV, flip."""
        c, size = self.config, self.size
        if rng.random() < c.mosaic:
            others = rng.integers(0, len(self.dataset), 3)
            parts = [resize_long_side(self.dataset.load(int(i)), size) for i in (index, *others)]
            sample = random_scale_translate(mosaic(parts, size, rng), (size, size), c.scale, c.translate, rng)
        else:
            sample = letterbox_sample(resize_long_side(self.dataset.load(index), size), size)
            if c.scale or c.translate:
                sample = random_scale_translate(sample, (size, size), c.scale, c.translate, rng)
        image, xyxy = sample.image, sample.xyxy
        if c.hsv_h or c.hsv_s or c.hsv_v:
            image = augment_hsv(image, (c.hsv_h, c.hsv_s, c.hsv_v), rng)
        if rng.random() < c.fliplr:
            image, xyxy = flip_horizontal(image, xyxy)
        return Sample(image, xyxy, sample.cls)


def collate(batch: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Stack images ``(B, 3, S, S)`` uint8 and join targets ``(M, 6)`` [image index, cls, cx, cy, w, h] px."""
    images = torch.stack([image for image, _ in batch])
    targets = [torch.cat([torch.full((len(t), 1), float(i)), t], 1) for i, (_, t) in enumerate(batch)]
    return images, torch.cat(targets) if targets else torch.zeros(0, 6)
