"""The ablation's shared feature cache: trackers stepping through one frame share one embedding per box."""

from __future__ import annotations

import numpy as np

from app.evaluate.ablation import FrameFeatureCache
from tests.fake_embedders import BoxEmbedder


def test_each_box_of_a_frame_is_embedded_once_whoever_asks():
    inner = BoxEmbedder()
    cache = FrameFeatureCache(inner)
    image = np.zeros((4, 4, 3), np.uint8)
    boxes = np.array([[1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12]], np.float32)
    expected = boxes[:, :3] / 100.0
    cache.start_frame()
    np.testing.assert_array_equal(cache.embed(image, boxes[:2]), expected[:2])
    np.testing.assert_array_equal(cache.embed(image, boxes[[2, 0]]), expected[[2, 0]])  # one new box, one cached
    assert inner.crops == 3 and cache.crops == 3
    assert cache.embed(image, boxes[:0]).shape == (0, 3)
    cache.start_frame()  # a new frame: the same coordinates are a new crop
    cache.embed(image, boxes[:1])
    assert cache.crops == 4
