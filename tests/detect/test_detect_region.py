"""Detection inside a region (``detector.roi = "zones"``): the region around a camera's zones, its window of the
letterboxed input on the stride grid, boxes mapped back to the full frame, and the region in the tracking hash."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logit

from app.analytics.zones import CameraZones, CountLine, Polygon
from app.config import DetectorConfig, load_job
from app.detect.classmap import ClassMap
from app.detect.decode import HeadGeometry
from app.detect.detector import Detector
from app.detect.letterbox import InputWindow, Letterbox, Region
from app.job.video_pipeline import detection_region


def test_region_around_points_grows_by_the_margin_and_stays_in_the_frame():
    region = Region.around(np.array([[100.0, 150.0], [500.0, 200.0]]), (640, 360), margin=0.1)  # 36 px
    assert region == pytest.approx(Region(64 / 640, 114 / 360, 536 / 640, 236 / 360))
    clipped = Region.around(np.array([[10.0, 20.0], [620.0, 90.0]]), (640, 360), margin=0.1)
    assert (clipped.x0, clipped.y0, clipped.x1) == (0.0, 0.0, 1.0)
    assert Region.around(np.array([[0.0, 10.0], [640.0, 350.0]]), (640, 360), margin=0.0) is None  # all of it
    with pytest.raises(ValueError, match="not a region"):
        Region(0.5, 0.2, 0.4, 0.9)


def test_window_covers_the_region_on_the_stride_grid():
    box = Letterbox.fit((360, 640), 640, 32)  # 384 x 640 input, 12 px of padding on top
    assert (box.input_shape, box.pad_top, box.ratio) == ((384, 640), 12, 1.0)
    window = box.window(Region(0.2, 0.4, 0.7, 0.6), 32)
    assert window == InputWindow(top=128, bottom=256, left=128, right=448)  # rows 144..216 + 12 px, cols 128..448
    assert all(v % 32 == 0 for v in (window.top, window.bottom, window.left, window.right))
    assert box.window(None, 32) == InputWindow(0, 384, 0, 640)
    half = Letterbox.fit((720, 1280), 640, 32)  # ratio 0.5
    assert half.window(Region(0.0, 0.5, 1.0, 1.0), 32) == InputWindow(192, 384, 0, 640)  # 180 + 12 px


class _OneBox:
    """A backend that remembers its input and reports one car at a fixed place of that input (window pixels):
    one level of stride 20 with one 20x10 anchor, box logits 0 at cell (1, 1): centre (30, 30), 20x10 px."""

    name = "stub"
    geometry = HeadGeometry(np.array([[[20.0, 10.0]]], np.float32), (20,), 2)

    def __init__(self) -> None:
        self.inputs: list[np.ndarray] = []

    def __call__(self, batch: np.ndarray) -> list[np.ndarray]:
        self.inputs.append(batch.copy())
        logits = np.full((len(batch), 7, 3, 3), -20.0, np.float32)  # nothing anywhere else
        logits[:, :, 1, 1] = [0.0, 0.0, 0.0, 0.0, logit(0.9), logit(0.95), logit(0.01)]  # box, objectness, car, bus
        return [logits]


def test_detector_runs_on_the_window_and_returns_full_frame_boxes():
    backend = _OneBox()
    detector = Detector(
        backend, ClassMap.identity(("car", "bus")), "sha", DetectorConfig(img_size=640, conf_threshold=0.5)
    )
    frame = np.random.default_rng(0).integers(0, 255, (360, 640, 3), np.uint8)
    region = Region(0.2, 0.4, 0.7, 0.6)
    found = detector.detect([frame, frame], region)
    window = Letterbox.fit((360, 640), 640, 32).window(region, 32)
    assert backend.inputs[0].shape == (2, window.bottom - window.top, window.right - window.left, 3)
    whole = Letterbox.fit((360, 640), 640, 32).apply(frame)
    np.testing.assert_array_equal(backend.inputs[0][0], window.crop(whole))  # the same pixels as the whole input
    # (30, 30) in the window is (158, 158) in the input, (158, 146) in the frame (12 px top padding)
    np.testing.assert_allclose(found[0].xyxy, [[148.0, 141.0, 168.0, 151.0]])
    assert found[0].cls.tolist() == [0]
    detector.detect([frame])
    assert backend.inputs[1].shape == (1, 384, 640, 3)  # no region: the whole input


def _zones(lines=(), polygons=()) -> CameraZones:
    return CameraZones("cam", (640, 360), lines=tuple(lines), polygons=tuple(polygons))


def test_the_region_comes_from_the_zones_only_when_asked_for_and_enters_the_tracking_hash(tmp_path):
    line = CountLine("l", ((100.0, 200.0), (500.0, 200.0)), ("down", "up"))
    square = Polygon("p", ((300.0, 150.0), (350.0, 150.0), (350.0, 180.0), (300.0, 180.0)), ("dwell",))
    zones = _zones([line], [square])
    config = load_job(None, {"detector": {"roi": "zones", "roi_margin": 0.1}})
    region = detection_region(config, zones)
    assert region == pytest.approx(Region(64 / 640, 114 / 360, 536 / 640, 236 / 360))
    assert detection_region(load_job(None, {}), zones) is None  # roi "full", the default
    assert detection_region(config, None) is None
    precomputed = load_job(None, {"detector": {"roi": "zones", "detections_dir": str(tmp_path)}})
    assert detection_region(precomputed, zones) is None
    moved = detection_region(config, _zones([CountLine("l", ((100.0, 300.0), (500.0, 300.0)), ("down", "up"))]))
    hashes = {config.tracking_hash(), config.tracking_hash(region.as_tuple()), config.tracking_hash(moved.as_tuple())}
    assert len(hashes) == 3
    assert config.tracking_hash(region.as_tuple()) == config.tracking_hash(detection_region(config, zones).as_tuple())
