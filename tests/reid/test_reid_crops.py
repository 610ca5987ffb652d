"""All boxes of a frame cut and resized in one call agree with resizing each crop on its own."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from app.reid.crops import IMAGENET_MEAN, IMAGENET_STD, clip_boxes, crops_to_tensor, cut_crops


def reference_crop(image: np.ndarray, box: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """One crop resized on its own by torch's bilinear interpolation (half-pixel centres, edge clamped)."""
    x1, y1, x2, y2 = box
    patch = torch.from_numpy(image[y1:y2, x1:x2].astype(np.float32)).permute(2, 0, 1)[None]
    return F.interpolate(patch, size=out_hw, mode="bilinear", align_corners=False)[0].permute(1, 2, 0).numpy()


def test_batched_crops_match_per_crop_reference():
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 256, (240, 320, 3), dtype=np.uint8), (5, 5), 1.5)
    boxes = np.array(
        [[0, 0, 320, 240], [10, 20, 74, 52], [100, 50, 300, 230], [5, 7, 25, 19], [250, 200, 320, 240]], np.float32
    )
    batch = cut_crops(image, boxes, (64, 128))
    assert batch.shape == (5, 64, 128, 3) and batch.dtype == np.uint8
    for crop, box in zip(batch, boxes.astype(int)):
        diff = np.abs(crop.astype(np.float32) - reference_crop(image, box, (64, 128)))
        assert diff.max() <= 2.0  # cv2's fixed-point weights vs float
        assert diff.mean() < 0.6


def test_boxes_are_clipped_to_the_frame():
    boxes = np.array([[-10, -5, 30, 20], [300, 200, 400, 300], [50, 50, 50, 50], [500, 500, 600, 600]])
    clipped = clip_boxes(boxes, (240, 320))
    assert clipped.tolist() == [[0, 0, 30, 20], [300, 200, 320, 240], [50, 50, 51, 51], [319, 239, 320, 240]]
    image = np.zeros((240, 320, 3), np.uint8)
    image[:, -1] = 200
    crops = cut_crops(image, boxes, (8, 16))
    assert crops.shape == (4, 8, 16, 3)
    assert (crops[3] == 200).all()  # fully outside: the 1-pixel edge sliver


def test_empty_box_list():
    assert cut_crops(np.zeros((10, 10, 3), np.uint8), np.zeros((0, 4)), (64, 128)).shape == (0, 64, 128, 3)


def test_crops_to_tensor_is_normalised_rgb():
    crops = np.zeros((2, 4, 8, 3), np.uint8)
    crops[..., 2] = 255  # red in BGR
    x = crops_to_tensor(crops)
    assert x.shape == (2, 3, 4, 8) and x.dtype == torch.float32
    expected_red = (1.0 - IMAGENET_MEAN[0]) / IMAGENET_STD[0]
    expected_blue = (0.0 - IMAGENET_MEAN[2]) / IMAGENET_STD[2]
    assert torch.allclose(x[:, 0], torch.full((2, 4, 8), expected_red))
    assert torch.allclose(x[:, 2], torch.full((2, 4, 8), expected_blue))
