"""``detector.backend/precision = "auto"``: what runs the network is chosen from the device and the CPU, said
in one line, and gives the same detections as explicit torch float32."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from app.config import DetectorConfig, load_job
from app.detect import runtime
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.detector import load_detector
from app.detect.model import build_model
from app.detect.runtime import choose_runtime
from app.errors import ConfigError
from app.job.video_pipeline import DetectorSource

CPU, CUDA = torch.device("cpu"), torch.device("cuda")


@pytest.fixture()
def no_bf16(monkeypatch):
    monkeypatch.setattr(runtime, "cpu_has_bf16", lambda: False)


@pytest.fixture()
def weights(tmp_path):
    torch.manual_seed(5)
    path = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint_from_model(build_model("yolov5n", 4), ("car", "bus", "truck", "van")), path)
    return path


def test_auto_runs_bfloat16_torch_where_the_cpu_has_it(monkeypatch):
    monkeypatch.setattr(runtime, "cpu_has_bf16", lambda: True)
    chosen = choose_runtime(DetectorConfig(), CPU)
    assert (chosen.backend, chosen.dtype) == ("torch", torch.bfloat16)
    assert chosen.describe() == "torch bfloat16 (auto: this CPU has bfloat16 instructions)"


def test_auto_runs_float32_onnxruntime_on_a_cpu_without_bfloat16(no_bf16):
    chosen = choose_runtime(DetectorConfig(), CPU)
    assert (chosen.backend, chosen.dtype) == ("onnx", torch.float32)
    capability = torch.backends.cpu.get_cpu_capability()
    assert chosen.describe() == f"onnxruntime float32 (auto: no bfloat16 on this CPU ({capability}))"
    explicit = choose_runtime(DetectorConfig(precision="float32"), CPU)
    assert (explicit.backend, explicit.dtype) == ("onnx", torch.float32)


def test_auto_falls_back_to_torch_without_onnxruntime(no_bf16, monkeypatch):
    monkeypatch.setattr(runtime, "onnxruntime_installed", lambda: False)
    chosen = choose_runtime(DetectorConfig(), CPU)
    assert (chosen.backend, chosen.dtype) == ("torch", torch.float32)
    assert "onnxruntime not installed" in chosen.reason
    with pytest.raises(ConfigError, match=r"detector.backend: ONNX Runtime is not installed"):
        choose_runtime(DetectorConfig(backend="onnx"), CPU)


def test_cuda_and_explicit_choices_stay_on_torch(no_bf16):
    assert choose_runtime(DetectorConfig(), CUDA).dtype == torch.float16
    assert choose_runtime(DetectorConfig(precision="float32"), CUDA).backend == "torch"
    pinned = choose_runtime(DetectorConfig(backend="torch"), CPU)
    assert (pinned.backend, pinned.dtype) == ("torch", torch.float32)
    assert choose_runtime(DetectorConfig(precision="bfloat16"), CPU).backend == "torch"


def test_impossible_combinations_are_config_errors():
    with pytest.raises(ConfigError, match="detector.precision: bfloat16 runs on the torch backend only"):
        choose_runtime(DetectorConfig(backend="onnx", precision="bfloat16"), CPU)
    with pytest.raises(ConfigError, match="detector.precision: float16 needs a CUDA device"):
        choose_runtime(DetectorConfig(precision="float16"), CPU)
    with pytest.raises(ConfigError, match="detector.backend: 'tvm' is not one of auto, torch, onnx"):
        choose_runtime(DetectorConfig(backend="tvm"), CPU)
    with pytest.raises(ConfigError, match=r"detector.backend"):
        load_job(None, {"detector": {"backend": "tvm"}})


def test_auto_detections_equal_torch_float32_and_the_job_says_what_ran(weights, no_bf16):
    auto = load_detector(weights, DetectorConfig())
    torch32 = load_detector(weights, DetectorConfig(backend="torch", precision="float32"))
    assert auto.backend.name == "onnxruntime" and torch32.backend.name == "torch"
    x = np.random.default_rng(2).random((2, 3, 192, 256), dtype=np.float32)
    np.testing.assert_allclose(auto.raw(x), torch32.raw(x), atol=1e-3, rtol=1e-4)
    source = DetectorSource(load_job(None, {"detector": {"weights": str(weights)}}))
    assert source.description.startswith("onnxruntime float32 (auto: no bfloat16 on this CPU")


def test_auto_finds_the_float32_boxes_on_real_images(yolov5n_dir, no_bf16):
    config = {"conf_threshold": 0.25, "batch_size": 2}
    auto = load_detector(yolov5n_dir / "yolov5n.pt", DetectorConfig(**config))
    torch32 = load_detector(yolov5n_dir / "yolov5n.pt", DetectorConfig(**config, backend="torch", precision="float32"))
    images = [cv2.imread(str(yolov5n_dir / name)) for name in ("bus.jpg", "zidane.jpg", "saoyan_test_frame300.png")]
    for a, b in zip(auto.detect(images), torch32.detect(images)):
        assert len(a) == len(b)
        order_a, order_b = np.lexsort(a.xyxy.T[::-1]), np.lexsort(b.xyxy.T[::-1])
        np.testing.assert_allclose(a.xyxy[order_a], b.xyxy[order_b], atol=0.01)  # pixels
        np.testing.assert_array_equal(a.cls[order_a], b.cls[order_b])
        np.testing.assert_allclose(a.conf[order_a], b.conf[order_b], atol=1e-4)
    assert sum(map(len, torch32.detect(images))) > 5
