"""NMS, letterbox geometry and class maps, on small inputs built here."""

from __future__ import annotations

import numpy as np
import pytest

from app.detect.classmap import COCO_NAMES, ClassMap
from app.detect.letterbox import Letterbox
from app.detect.nms import nms, suppress


def _brute_force_nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> list[int]:
    """Textbook greedy NMS, one pair at a time."""
    order = sorted(range(len(scores)), key=lambda i: -scores[i])
    keep: list[int] = []
    for i in order:
        ok = True
        for j in keep:
            x1, y1 = max(boxes[i, 0], boxes[j, 0]), max(boxes[i, 1], boxes[j, 1])
            x2, y2 = min(boxes[i, 2], boxes[j, 2]), min(boxes[i, 3], boxes[j, 3])
            inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
            area = lambda b: (b[2] - b[0]) * (b[3] - b[1])  # noqa: E731
            if inter / (area(boxes[i]) + area(boxes[j]) - inter) > iou:
                ok = False
                break
        if ok:
            keep.append(i)
    return keep


def test_nms_matches_brute_force_on_random_boxes():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(1, 60))
        xy = rng.uniform(0, 100, (n, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(5, 40, (n, 2))], 1).astype(np.float32)
        scores = rng.permutation(n).astype(np.float32) / n + 0.01  # distinct scores: one right answer
        got = nms(boxes, scores, 0.45).tolist()
        assert got == _brute_force_nms(boxes.astype(np.float64), scores, 0.45)


def _rows(boxes_xywh, obj, class_probs) -> np.ndarray:
    return np.array([[*b, o, *p] for b, o, p in zip(boxes_xywh, obj, class_probs)], np.float32)


def test_suppress_is_class_aware_and_uses_objectness_times_class():
    rows = _rows(
        [(50, 50, 20, 20), (51, 50, 20, 20), (50, 51, 20, 20), (200, 200, 10, 10)],
        [0.9, 0.8, 0.9, 0.3],
        [(0.9, 0.1), (0.8, 0.2), (0.1, 0.7), (0.9, 0.1)],  # 3rd box overlaps but is class 1; 4th: 0.27 < 0.3
    )
    found = suppress(rows, conf_threshold=0.3, iou_threshold=0.45)
    assert found.cls.tolist() == [0, 1]
    assert found.conf.tolist() == pytest.approx([0.81, 0.63])
    assert found.xyxy[0].tolist() == [40, 40, 60, 60]


def test_suppress_drops_rows_whose_best_class_is_not_kept():
    rows = _rows([(50, 50, 20, 20), (150, 50, 20, 20)], [0.9, 0.9], [(0.8, 0.6), (0.1, 0.9)])
    found = suppress(rows, 0.25, 0.45, kept_classes=np.array([False, True]))
    assert found.cls.tolist() == [1] and found.xyxy[0, 0] == 140  # no fallback to the second class


def test_suppress_keeps_at_most_max_det():
    xy = np.arange(50, dtype=np.float32)[:, None] * 30
    rows = np.concatenate([xy, xy, np.full((50, 2), 10.0), np.full((50, 1), 0.9), np.full((50, 1), 0.9)], 1)
    assert len(suppress(rows, 0.5, 0.45, max_det=7).conf) == 7


@pytest.mark.parametrize("shape", [(1080, 1920), (720, 1280), (360, 640), (1080, 810), (100, 1000), (33, 47)])
def test_letterbox_rect_is_a_multiple_of_32_and_inverts(shape):
    box = Letterbox.fit(shape, 640, 32, rect=True)
    h, w = box.input_shape
    assert h % 32 == 0 and w % 32 == 0 and max(h, w) == 640
    source = np.array([[0, 0, shape[1], shape[0]], [10.5, 7.25, 20, 30]], np.float32)
    in_input = source.copy()
    in_input[:, [0, 2]] = in_input[:, [0, 2]] * box.ratio + box.pad_left
    in_input[:, [1, 3]] = in_input[:, [1, 3]] * box.ratio + box.pad_top
    np.testing.assert_allclose(box.boxes_to_source(in_input), source, atol=1e-3)
    image = np.zeros((*shape, 3), np.uint8)
    assert box.apply(image).shape == (h, w, 3)


def test_letterbox_square_pads_with_114_and_clips_boxes():
    box = Letterbox.fit((360, 640), 640, 32, rect=False)
    assert box.input_shape == (640, 640) and (box.pad_left, box.pad_top) == (0, 140)
    out = box.apply(np.zeros((360, 640, 3), np.uint8))
    assert (out[:140] == 114).all() and (out[140:500] == 0).all() and (out[500:] == 114).all()
    clipped = box.boxes_to_source(np.array([[-20, 100, 700, 600]], np.float32))
    assert clipped.tolist() == [[0, 0, 640, 360]]


def test_coco_classes_map_to_vehicles():
    cmap = ClassMap.vehicles(COCO_NAMES)
    assert cmap.names == ("car", "bus", "truck", "van")
    assert {i: int(cmap.to_output[i]) for i in np.flatnonzero(cmap.kept)} == {2: 0, 5: 1, 7: 2}
    assert ClassMap.vehicles(COCO_NAMES, van_from="truck").to_output[7] == 3


def test_visdrone_and_own_names_map_by_name():
    visdrone = ("pedestrian", "people", "bicycle", "car", "van", "truck", "tricycle", "awning-tricycle", "bus", "motor")
    cmap = ClassMap.vehicles(visdrone)
    assert cmap.to_output.tolist() == [-1, -1, -1, 0, 3, 2, -1, -1, 1, -1]
    assert ClassMap.vehicles(("Car", "Bus", "Truck", "Van")).to_output.tolist() == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="maps to car"):
        ClassMap.vehicles(("person", "dog"))
    with pytest.raises(ValueError, match="van class 'lorry'"):
        ClassMap.vehicles(COCO_NAMES, van_from="lorry")
