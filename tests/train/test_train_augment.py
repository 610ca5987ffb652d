"""Augmentation keeps boxes on their objects: mosaic, scale/translate, flip; it is seeded per (seed, epoch, index)."""

from __future__ import annotations

import numpy as np
import torch

from app.config import AugmentConfig
from app.train.augment import (
    TrainingImages,
    augment_hsv,
    collate,
    flip_horizontal,
    mosaic,
    random_scale_translate,
)
from app.train.datasets import Sample

COLOURS = np.array([[0, 0, 255], [0, 255, 0], [255, 0, 0], [0, 255, 255]], np.uint8)


def painted(seed: int, size=(90, 160)) -> Sample:
    """A grey image with two non-overlapping solid boxes, coloured by class."""
    rng = np.random.default_rng(seed)
    image = np.full((*size, 3), 60, np.uint8)
    boxes, classes = [], []
    for x0, x1 in [(10, 60), (90, 150)]:
        y0 = int(rng.integers(5, 40))
        c = int(rng.integers(0, 4))
        image[y0 : y0 + 40, x0:x1] = COLOURS[c]
        boxes.append([x0, y0, x1, y0 + 40])
        classes.append(c)
    return Sample(image, np.array(boxes, np.float32), np.array(classes, np.int64))


class FakeDataset:
    def __init__(self, n: int) -> None:
        self.samples = [painted(i) for i in range(n)]

    def __len__(self) -> int:
        return len(self.samples)

    def load(self, i: int) -> Sample:
        return self.samples[i]


def assert_boxes_on_objects(sample: Sample) -> None:
    """Every box is inside the image and its centre pixel has its class colour."""
    h, w = sample.image.shape[:2]
    assert len(sample.xyxy) == len(sample.cls)
    for (x1, y1, x2, y2), c in zip(sample.xyxy, sample.cls):
        assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h
        centre = sample.image[int((y1 + y2) / 2), int((x1 + x2) / 2)].astype(int)
        assert np.abs(centre - COLOURS[c]).max() < 40, (centre, c)


def test_flip_mirrors_boxes():
    sample = painted(0)
    image, xyxy = flip_horizontal(sample.image, sample.xyxy)
    np.testing.assert_array_equal(xyxy[0], [160 - 60, sample.xyxy[0, 1], 160 - 10, sample.xyxy[0, 3]])
    assert_boxes_on_objects(Sample(image, xyxy, sample.cls))


def test_mosaic_and_scale_translate_keep_boxes_on_objects():
    rng = np.random.default_rng(0)
    for _ in range(5):
        combined = mosaic([painted(int(s)) for s in rng.integers(0, 100, 4)], 160, rng)
        assert combined.image.shape == (320, 320, 3)
        assert_boxes_on_objects(combined)
        cut = random_scale_translate(combined, (160, 160), scale=0.5, translate=0.1, rng=rng)
        assert cut.image.shape == (160, 160, 3)
        assert_boxes_on_objects(cut)


def test_training_images_are_square_seeded_and_on_objects():
    images = TrainingImages(FakeDataset(6), 128, AugmentConfig(hsv_h=0, hsv_s=0, hsv_v=0), seed=1)
    image, targets = images[2]
    assert image.shape == (3, 128, 128) and image.dtype == torch.uint8 and targets.shape[1] == 5
    again, same_targets = images[2]
    assert torch.equal(image, again) and torch.equal(targets, same_targets)
    images.set_epoch(1)
    assert not torch.equal(images[2][0], image)
    for i in range(6):
        image, targets = images[i]
        bgr = np.ascontiguousarray(image.numpy().transpose(1, 2, 0)[..., ::-1])
        cx, cy, w, h = targets[:, 1:].numpy().T
        xyxy = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)
        assert_boxes_on_objects(Sample(bgr, xyxy, targets[:, 0].numpy().astype(np.int64)))
    batch, joined = collate([images[0], images[1]])
    assert batch.shape == (2, 3, 128, 128)
    assert set(joined[:, 0].tolist()) <= {0.0, 1.0} and joined.shape[1] == 6


def test_without_mosaic_the_image_is_letterboxed():
    images = TrainingImages(FakeDataset(2), 160, AugmentConfig.off())
    image, targets = images[0]
    # 160 x 90 -> 160 x 90 in a 160 square, padded 35 px above and below
    assert (image[:, :30, :] == 114).all() and (image[:, -30:, :] == 114).all()
    np.testing.assert_allclose(targets[0, 1:].numpy(), [35, 35 + painted(0).xyxy[0, 1] + 20, 50, 40], atol=1)


def test_hsv_changes_colour_not_shape():
    image = painted(0).image
    out = augment_hsv(image, (0.015, 0.7, 0.4), np.random.default_rng(3))
    assert out.shape == image.shape and out.dtype == np.uint8 and not np.array_equal(out, image)
