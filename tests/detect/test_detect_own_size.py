"""``detector.own_size``: a frame smaller than the letterbox is also detected at its own size, and a vehicle both sizes
found keeps one box, the better (issue 28: video2's 320 x 240 camera, docs/count-errors.md)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logit

from app.config import DetectorConfig, load_job
from app.detect.classmap import ClassMap
from app.detect.decode import HeadGeometry
from app.detect.detector import Detector, own_size
from app.detect.letterbox import Region

STRIDE = 20
ANCHOR = (20.0, 10.0)


class _Reports:
    """A backend that reports, for each input shape (height, width), vehicles at given places of its input: (cx, cy,
    w, h, objectness, class) in input pixels (class 0 car, 1 bus), on one level of stride 20 with one 20 x 10
    anchor (the decoding inverted)."""

    name = "stub"
    geometry = HeadGeometry(np.array([[ANCHOR]], np.float32), (STRIDE,), 2)

    def __init__(self, by_shape: dict[tuple[int, int], list[tuple[float, float, float, float, float, int]]]) -> None:
        self.by_shape = by_shape
        self.shapes: list[tuple[int, ...]] = []

    def __call__(self, batch: np.ndarray) -> list[np.ndarray]:
        self.shapes.append(batch.shape)
        height, width = batch.shape[1:3]
        logits = np.full((len(batch), 7, -(-height // STRIDE), -(-width // STRIDE)), -20.0, np.float32)
        for cx, cy, w, h, objectness, cls in self.by_shape.get((height, width), []):
            gx, gy = int(cx // STRIDE), int(cy // STRIDE)
            offset = [((c / STRIDE - g) + 0.5) / 2 for c, g in ((cx, gx), (cy, gy))]
            size = [np.sqrt(s / a) / 2 for s, a in ((w, ANCHOR[0]), (h, ANCHOR[1]))]
            classes = [0.95, 0.01] if cls == 0 else [0.01, 0.95]
            logits[:, :, gy, gx] = [*logit(offset + size), logit(objectness), *logit(classes)]
        return [logits]


def _detector(backend: _Reports, own: bool) -> Detector:
    config = DetectorConfig(img_size=640, conf_threshold=0.25, own_size=own)
    return Detector(backend, ClassMap.identity(("car", "bus")), "sha", config)


def test_own_size_is_the_longer_side_on_the_stride_grid():
    assert (own_size((240, 320)), own_size((176, 320)), own_size((288, 352)), own_size((360, 640))) == (
        320,
        320,
        352,
        640,
    )


def test_a_small_frame_is_also_detected_at_its_own_size_and_a_vehicle_both_sizes_found_is_one_box():
    frame = np.zeros((240, 320, 3), np.uint8)
    # at 640 (ratio 2, 640 x 480): a weak box of the car at (50, 50) 20 x 10 in the frame; at its own size (ratio 1,
    # 320 x 256, 8 px padding on top) the same car scored higher, and a second car the enlarged frame missed
    shapes = {(480, 640): [(100.0, 100.0, 40.0, 20.0, 0.5, 0)], (256, 320): [(50.0, 58.0, 20.0, 10.0, 0.9, 0)]}
    shapes[(256, 320)].append((200.0, 108.0, 20.0, 10.0, 0.9, 0))
    backend = _Reports(shapes)
    found = _detector(backend, own=True).detect([frame])[0]
    assert [shape[1:3] for shape in backend.shapes] == [(480, 640), (256, 320)]
    np.testing.assert_allclose(found.xyxy, [[40, 45, 60, 55], [190, 95, 210, 105]], atol=1e-3)
    np.testing.assert_allclose(found.conf, [0.9 * 0.95] * 2, rtol=1e-5)  # the weak duplicate went
    off = _detector(_Reports(shapes), own=False).detect([frame])[0]
    np.testing.assert_allclose(off.xyxy, [[40, 45, 60, 55]], atol=1e-3)
    np.testing.assert_allclose(off.conf, [0.5 * 0.95], rtol=1e-5)
    # the two sizes calling the vehicle a car and a bus: still one vehicle, the better-scored box
    shapes[(480, 640)] = [(100.0, 100.0, 40.0, 20.0, 0.5, 1)]
    found = _detector(_Reports(shapes), own=True).detect([frame])[0]
    assert found.cls.tolist() == [0, 0] and len(found.xyxy) == 2
    # the letterbox's box the better one: the own size's goes, and the other car of the own size stays
    shapes[(480, 640)] = [(100.0, 100.0, 40.0, 20.0, 0.95, 1)]
    found = _detector(_Reports(shapes), own=True).detect([frame])[0]
    np.testing.assert_allclose(found.xyxy, [[40, 45, 60, 55], [190, 95, 210, 105]], atol=1e-3)
    assert found.cls.tolist() == [1, 0]


def test_within_one_size_the_nms_stays_per_class():
    """A car and a bus box of one place at the same size both stay, as without own_size (``tracker.duplicate_iou``
    is what drops such pairs); only a box of the other size is merged away."""
    frame = np.zeros((240, 320, 3), np.uint8)
    both = [(50.0, 58.0, 40.0, 20.0, 0.9, 0), (62.0, 58.0, 40.0, 20.0, 0.8, 1)]  # IoU 0.54, two cells of the grid
    found = _detector(_Reports({(256, 320): both}), own=True).detect([frame])[0]
    assert found.cls.tolist() == [0, 1]
    np.testing.assert_allclose(found.xyxy, [[30, 40, 70, 60], [42, 40, 82, 60]], atol=1e-3)


def test_the_own_size_pass_maps_padding_windows_and_the_frame_edge_back_to_the_frame():
    # a portrait 240 x 320 (W x H) frame: at its own size 256 x 320 of input, 8 px padding on the left
    portrait = np.zeros((320, 240, 3), np.uint8)
    backend = _Reports({(320, 256): [(28.0, 50.0, 20.0, 10.0, 0.9, 0), (12.0, 100.0, 20.0, 10.0, 0.9, 0)]})
    found = _detector(backend, own=True).detect([portrait])[0]
    assert [shape[1:3] for shape in backend.shapes] == [(640, 480), (320, 256)]
    # (28, 50) is (20, 50) in the frame; (12, 100) is (4, 100), its box cut at the frame's left edge
    np.testing.assert_allclose(found.xyxy, [[10, 45, 30, 55], [0, 95, 14, 105]], atol=1e-3)
    # the right half of a 320 x 240 frame: at its own size the window starts at column 160 of the input
    region = Region(0.5, 0.0, 1.0, 1.0)
    backend = _Reports({(256, 160): [(20.0, 58.0, 20.0, 10.0, 0.9, 0)]})
    found = _detector(backend, own=True).detect([np.zeros((240, 320, 3), np.uint8)], region)[0]
    assert [shape[1:3] for shape in backend.shapes] == [(480, 320), (256, 160)]
    np.testing.assert_allclose(found.xyxy, [[170, 45, 190, 55]], atol=1e-3)


def test_a_frame_at_or_over_the_letterbox_size_runs_once_as_without_it():
    frame = np.zeros((360, 640, 3), np.uint8)
    boxes = {(384, 640): [(100.0, 100.0, 40.0, 20.0, 0.9, 0)]}
    on, off = _Reports(boxes), _Reports(boxes)
    with_it, without = _detector(on, own=True).detect([frame])[0], _detector(off, own=False).detect([frame])[0]
    assert on.shapes == off.shapes == [(1, 384, 640, 3)]
    np.testing.assert_array_equal(with_it.xyxy, without.xyxy)
    np.testing.assert_array_equal(with_it.conf, without.conf)
    assert len(with_it.xyxy) == 1


def test_own_size_enters_the_tracking_hash_only_when_on():
    base = load_job(None)
    assert load_job(None, {"detector": {"own_size": False}}).tracking_hash() == base.tracking_hash()
    assert load_job(None, {"detector": {"own_size": True}}).tracking_hash() != base.tracking_hash()
    assert load_job(None, {"detector": {"own_size": True}}).tracking_changes(
        {"detector": {}, "tracker": {}, "video": {}}
    ) == ["detector.own_size: false -> true"]


@pytest.mark.parametrize("value", ["yes", 1])
def test_own_size_takes_true_or_false_only(tmp_path, value):
    from app.errors import ConfigError

    job = tmp_path / "job.toml"
    job.write_text(f"[detector]\nown_size = {value!r}\n".replace("'", '"'))
    with pytest.raises(ConfigError, match="detector.own_size: expected true or false"):
        load_job(job)


def test_the_own_size_option_of_detect_sets_the_setting(tmp_path, monkeypatch):
    import click
    from click.testing import CliRunner

    from app.cli import main

    seen = []

    def load_detector(weights, config, **options):
        seen.append(config.own_size)
        raise click.exceptions.Exit(0)

    monkeypatch.setattr("app.detect.detector.load_detector", load_detector)
    weights, video = tmp_path / "w.pt", tmp_path / "cam.avi"
    weights.write_bytes(b"not read")
    video.write_bytes(b"not read")
    on = tmp_path / "on.toml"
    on.write_text("[detector]\nown_size = true\n")
    for extra in ([], ["--own-size"], ["--job", str(on)], ["--job", str(on), "--no-own-size"]):
        CliRunner().invoke(main, ["detect", str(video), "--weights", str(weights), "--out", str(tmp_path), *extra])
    assert seen == [False, True, True, False]


def test_own_size_with_det_files_is_named_not_silently_ignored(tmp_path):
    from click.testing import CliRunner

    from app.cli import main

    (tmp_path / "videos").mkdir()
    args = ["process", str(tmp_path / "videos"), "--db", str(tmp_path / "t.duckdb"), "--detections", str(tmp_path)]
    result = CliRunner().invoke(main, [*args, "--own-size"])
    assert "note: detector.own_size has no effect with det files" in result.stderr, result.output
    assert "note: detector.own_size" not in CliRunner().invoke(main, args).stderr
