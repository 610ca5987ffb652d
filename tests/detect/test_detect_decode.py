"""Decoding the head's raw maps in numpy (app.detect.decode), on random maps of a small Detect head."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from app.detect.decode import HeadGeometry, candidate_rows, decode_all
from app.detect.head import Detect
from app.detect.nms import suppress

ANCHORS = [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], [116, 90, 156, 198, 373, 326]]
SHAPES = [(12, 20), (6, 10), (3, 5)]  # a 96x160 input at strides 8, 16, 32


@pytest.fixture(scope="module")
def head() -> Detect:
    torch.manual_seed(0)
    detect = Detect(4, ANCHORS, [8, 16, 24], [8, 16, 32]).eval()
    for conv in detect.m:  # spread the logits so that some objectness passes any threshold and some does not
        torch.nn.init.normal_(conv.weight, std=1.0)
    return detect


def _features(batch: int) -> list[torch.Tensor]:
    generator = torch.Generator().manual_seed(batch)
    return [torch.randn(batch, c, h, w, generator=generator) for c, (h, w) in zip([8, 16, 24], SHAPES)]


def _yolov5_rows(maps: list[np.ndarray]) -> np.ndarray:
    """YOLOv5's eval output, one cell at a time: ``(B, N, 9)``, rows ordered level, anchor, row, column."""
    sigmoid = np.vectorize(lambda v: 1 / (1 + math.exp(-v)))
    images = []
    for b in range(maps[0].shape[0]):
        rows = []
        for level, (m, stride) in enumerate(zip(maps, (8, 16, 32))):
            for a in range(3):
                for y in range(m.shape[2]):
                    for x in range(m.shape[3]):
                        p = sigmoid(m[b, a * 9 : (a + 1) * 9, y, x].astype(np.float64))
                        w, h = ANCHORS[level][2 * a : 2 * a + 2]
                        box = [(p[0] * 2 - 0.5 + x) * stride, (p[1] * 2 - 0.5 + y) * stride,
                               (p[2] * 2) ** 2 * w, (p[3] * 2) ** 2 * h]  # fmt: skip
                        rows.append([*box, *p[4:]])
        images.append(rows)
    return np.asarray(images)


@pytest.mark.parametrize("channels_last", [False, True])
def test_decode_all_is_yolov5s_eval_output(head, channels_last):
    features = _features(3)
    if channels_last:  # torch's CPU backend gives strided maps; numpy must read them as they are
        features = [f.contiguous(memory_format=torch.channels_last) for f in features]
    with torch.inference_mode():
        maps = [m.numpy() for m in head(features)]
    assert maps[0].shape == (3, 27, 12, 20)
    got = decode_all(maps, HeadGeometry.of(head))
    want = _yolov5_rows(maps)
    assert got.shape == want.shape == (3, 3 * (240 + 60 + 15), 9)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-4)


def test_candidate_rows_are_the_rows_above_the_threshold_in_the_same_order(head):
    features = _features(4)
    features[0][2] = -50.0  # image 2 gets no row at all at the smallest stride
    with torch.inference_mode():
        maps = [m.numpy() for m in head(features)]
    geometry = HeadGeometry.of(head)
    full = decode_all(maps, geometry)
    rows = candidate_rows(maps, geometry, 0.6)
    assert len(rows) == 4
    for everything, picked in zip(full, rows):
        above = everything[everything[:, 4] > 0.6]
        assert 0 < len(picked) < len(everything)
        np.testing.assert_array_equal(picked, above)
        a, b = suppress(everything, 0.6, 0.45), suppress(picked, 0.6, 0.45)
        np.testing.assert_array_equal(a.xyxy, b.xyxy)
        np.testing.assert_array_equal(a.cls, b.cls)


def test_geometry_survives_the_graphs_metadata(head):
    geometry = HeadGeometry.of(head)
    back = HeadGeometry.from_metadata({"other": "x", **geometry.to_metadata()})
    np.testing.assert_array_equal(back.anchors, geometry.anchors)
    assert (back.strides, back.nc, back.na, back.no) == ((8, 16, 32), 4, 3, 9)


def test_maps_that_do_not_fit_the_head_are_refused(head):
    with torch.inference_mode():
        maps = [m.numpy() for m in head(_features(1))]
    with pytest.raises(ValueError, match="2 head maps for 3 levels"):
        candidate_rows(maps[:2], HeadGeometry.of(head), 0.25)
