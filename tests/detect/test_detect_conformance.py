"""Imported official YOLOv5n gives the reference implementation's outputs (../shared/.../reference/).

(a) the full raw Detect output on the reference's own letterboxed inputs; (b) boxes after our letterbox and NMS
from the original images, all six cases; (c) the same through ONNX Runtime; (d) nearly the same with a
bfloat16 network, where the CPU has it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.common.boxes import box_iou
from app.config import DetectorConfig
from app.detect.detector import Detector, load_detector
from app.detect.letterbox import Letterbox
from app.detect.onnx_export import export_onnx
from app.detect.runtime import cpu_has_bf16

BOX_PX_RAW, SCORE_RAW = 0.02, 1e-4
BOX_PX_NMS, SCORE_NMS = 0.5, 1e-3
CONFORMANCE = DetectorConfig(conf_threshold=0.25, iou_threshold=0.45, img_size=640, precision="float32")


def _input_png(yolov5n_dir: Path, case: str) -> np.ndarray:
    """The reference's letterboxed input as ``(1, 3, H, W)`` float32 RGB / 255."""
    bgr = cv2.imread(str(yolov5n_dir / "reference" / f"{case}_input.png"))
    return (np.ascontiguousarray(bgr[:, :, ::-1].transpose(2, 0, 1))[None] / np.float32(255)).astype(np.float32)


@pytest.fixture(scope="module")
def onnx_file(yolov5n_pt: Path, tmp_path_factory) -> Path:
    return export_onnx(yolov5n_pt, tmp_path_factory.mktemp("onnx") / "yolov5n.onnx", img_size=640)


@pytest.fixture(scope="module")
def detectors(yolov5n_pt: Path, onnx_file: Path) -> dict[tuple[str, bool], Detector]:
    """(backend, rect) -> detector over all 80 COCO classes (raw mode)."""
    return {
        (name, rect): load_detector(weights, CONFORMANCE, raw_classes=True, rect=rect)
        for name, weights in (("torch", yolov5n_pt), ("onnx", onnx_file))
        for rect in (True, False)
    }


@pytest.mark.parametrize("backend", ["torch", "onnx"])
@pytest.mark.parametrize("stem", ["zidane", "saoyan_test_frame300"])
def test_raw_detect_output_matches_reference(detectors, yolov5n_dir, stem, backend):
    reference = np.load(yolov5n_dir / "reference" / f"{stem}_rect640_raw.npz")["raw"]
    ours = detectors[(backend, True)].raw(_input_png(yolov5n_dir, f"{stem}_rect640"))[0]
    assert ours.shape == reference.shape == (15120, 85)
    box_diff = np.abs(ours[:, :4] - reference[:, :4]).max()
    score_diff = np.abs(ours[:, 4:] - reference[:, 4:]).max()
    assert box_diff < BOX_PX_RAW, f"max box term diff {box_diff:.4g} px"
    assert score_diff < SCORE_RAW, f"max score diff {score_diff:.3g}"


def test_letterbox_reproduces_reference_inputs(yolov5n_dir, expected, cases):
    for case in cases:
        record = expected[case]
        image = cv2.imread(str(yolov5n_dir / record["image"]))
        box = Letterbox.fit(image.shape[:2], 640, 32, rect=case.endswith("rect640"))
        assert [1, 3, *box.input_shape] == record["input_shape"], case
        assert box.ratio == pytest.approx(record["letterbox_ratio"][0])
        assert [box.pad_left, box.pad_top] == record["letterbox_pad"], case
        reference = cv2.imread(str(yolov5n_dir / "reference" / f"{case}_input.png"))
        np.testing.assert_array_equal(box.apply(image), reference, err_msg=case)


@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_boxes_after_nms_match_reference_on_all_cases(detectors, yolov5n_dir, expected, cases, backend):
    for case in cases:
        record = expected[case]
        image = cv2.imread(str(yolov5n_dir / record["image"]))
        found = detectors[(backend, case.endswith("rect640"))].detect([image])[0]
        reference = np.asarray(record["boxes_xyxy_conf_cls"], np.float64).reshape(-1, 6)
        assert len(found) == len(reference), f"{case}: {len(found)} boxes, reference {len(reference)}"
        np.testing.assert_array_equal(found.cls, reference[:, 5].astype(np.int64), err_msg=case)
        assert np.abs(found.xyxy - reference[:, :4]).max() < BOX_PX_NMS, case
        assert np.abs(found.conf - reference[:, 4]).max() < SCORE_NMS, case


@pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU has no bfloat16 instructions")
def test_bfloat16_boxes_after_nms_stay_close_to_the_reference(yolov5n_pt, yolov5n_dir, expected, cases):
    config = DetectorConfig(conf_threshold=0.25, iou_threshold=0.45, img_size=640, precision="bfloat16")
    detectors = {rect: load_detector(yolov5n_pt, config, raw_classes=True, rect=rect) for rect in (True, False)}
    for case in cases:
        record = expected[case]
        image = cv2.imread(str(yolov5n_dir / record["image"]))
        found = detectors[case.endswith("rect640")].detect([image])[0]
        reference = np.asarray(record["boxes_xyxy_conf_cls"], np.float64).reshape(-1, 6)
        assert abs(len(found) - len(reference)) <= 1, case  # a box scored at the threshold may cross it
        iou = box_iou(reference[:, :4], found.xyxy.astype(np.float64))
        best = iou.argmax(1)
        strong = reference[:, 4] > 0.35
        assert (iou.max(1)[strong] > 0.9).all(), case
        assert (found.cls[best][strong] == reference[strong, 5]).all(), case
        assert np.abs(found.conf[best][strong] - reference[strong, 4]).max() < 0.03, case


def test_onnx_runtime_matches_torch(detectors, yolov5n_dir):
    x = _input_png(yolov5n_dir, "bus_rect640")  # 640 x 480: the graph's spatial axes are dynamic
    batch = np.concatenate([x, x[:, :, ::-1].copy()])  # and so is its batch axis
    torch_out = detectors[("torch", True)].raw(batch)
    onnx_out = detectors[("onnx", True)].raw(batch)
    assert onnx_out.shape == torch_out.shape == (2, 18900, 85)
    assert np.abs(onnx_out[..., :4] - torch_out[..., :4]).max() < BOX_PX_RAW
    assert np.abs(onnx_out[..., 4:] - torch_out[..., 4:]).max() < SCORE_RAW


def test_vehicle_mode_maps_coco_classes_and_drops_the_rest(vehicle_detector, yolov5n_dir, expected):
    detector = vehicle_detector
    assert detector.class_names == ("car", "bus", "truck", "van")
    bus, zidane = (cv2.imread(str(yolov5n_dir / name)) for name in ("bus.jpg", "zidane.jpg"))
    on_bus, on_zidane = detector.detect([bus, zidane])  # two sizes in one call
    reference = np.asarray(expected["bus_rect640"]["boxes_xyxy_conf_cls"])
    coco_bus = reference[reference[:, 5] == 5]  # persons (0) are dropped, bus (5) becomes 1
    assert on_bus.cls.tolist() == [1] * len(coco_bus)
    assert np.abs(on_bus.xyxy - coco_bus[:, :4]).max() < BOX_PX_NMS
    assert len(on_zidane) == 0  # persons and a tie only


def test_batched_frames_give_the_same_boxes_as_single_frames(vehicle_detector, yolov5n_dir):
    detector = vehicle_detector  # batches of 2: the two full frames go together, the crop (another shape) alone
    frame = cv2.imread(str(yolov5n_dir / "saoyan_test_frame300.png"))
    frames = [frame, frame[40:300, 100:500].copy(), np.ascontiguousarray(frame[:, ::-1])]
    batched = detector.detect(frames)
    for image, together in zip(frames, batched):
        alone = detector.detect([image])[0]
        assert len(alone) == len(together) > 0
        assert np.abs(alone.xyxy - together.xyxy).max() < 1e-2
        assert np.abs(alone.conf - together.conf).max() < 1e-4
    assert batched[0].cls.tolist() == [0] * len(batched[0])  # the reference finds only COCO cars (2) here: car 0
