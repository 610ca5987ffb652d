"""Device selection (CUDA when asked for and present, a one-line config error when it is not), reduced
precision (bfloat16 on CPUs that have it, float16 on CUDA), and the detector's stage clock."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.config import DetectorConfig
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.detector import load_detector
from app.detect.model import build_model
from app.detect.runtime import cpu_has_bf16
from app.errors import ConfigError


@pytest.fixture()
def weights(tmp_path):
    torch.manual_seed(3)
    path = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint_from_model(build_model("yolov5n", 4), ("car", "bus", "truck", "van")), path)
    return path


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_asked_for_without_cuda_is_a_config_error(weights):
    with pytest.raises(ConfigError, match=r"detector.device: 'cuda' asked for, but CUDA is not available"):
        load_detector(weights, DetectorConfig(device="cuda"))


def test_float16_on_the_cpu_is_a_config_error(weights):
    with pytest.raises(ConfigError, match="detector.precision: float16 needs a CUDA device"):
        load_detector(weights, DetectorConfig(device="cpu", precision="float16"))
    assert load_detector(weights, DetectorConfig(precision="float32")).backend.dtype == torch.float32
    expected = torch.bfloat16 if cpu_has_bf16() else torch.float32
    assert load_detector(weights, DetectorConfig(precision="auto")).backend.dtype == expected


@pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU has no bfloat16 instructions")
def test_bfloat16_network_keeps_a_float32_head_and_agrees_with_float32(weights):
    x = np.random.default_rng(0).random((2, 3, 256, 320), dtype=np.float32)
    bf16 = load_detector(weights, DetectorConfig(precision="bfloat16"))
    single = load_detector(weights, DetectorConfig(precision="float32"))
    assert bf16.backend.model.layers[-1].m[0].weight.dtype == torch.float32
    got, want = bf16.raw(x), single.raw(x)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got[..., :4], want[..., :4], atol=1.5, rtol=2e-2)  # pixels
    np.testing.assert_allclose(got[..., 4:], want[..., 4:], atol=3e-2)  # probabilities


def test_detect_times_preprocess_network_and_postprocess(weights):
    detector = load_detector(weights, DetectorConfig(batch_size=2))
    frames = [np.zeros((240, 320, 3), np.uint8)] * 3
    detector.detect(frames)
    first = detector.clock.snapshot()
    assert set(first) == {"preprocess", "detector", "postprocess"} and min(first.values()) > 0
    detector.detect(frames[:1])
    assert all(0 < v < first[k] + 10 for k, v in detector.clock.since(first).items())


def test_unknown_device_and_backend_are_config_errors(weights):
    with pytest.raises(ConfigError, match="detector.device"):
        load_detector(weights, DetectorConfig(device="abacus"))
    with pytest.raises(ConfigError, match="detector.backend"):
        load_detector(weights, DetectorConfig(backend="tensorrt"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_backend_matches_cpu(weights):
    x = np.random.default_rng(0).random((2, 3, 256, 320), dtype=np.float32)
    cpu = load_detector(weights, DetectorConfig(device="cpu")).raw(x)
    cuda = load_detector(weights, DetectorConfig(device="cuda")).raw(x)
    np.testing.assert_allclose(cuda, cpu, atol=2e-2, rtol=1e-3)
    frame = (np.random.default_rng(1).random((300, 500, 3)) * 255).astype(np.uint8)
    on_cuda = load_detector(weights, DetectorConfig(device="cuda", conf_threshold=0.2)).detect([frame])[0]
    on_cpu = load_detector(weights, DetectorConfig(device="cpu", conf_threshold=0.2)).detect([frame])[0]
    assert abs(len(on_cuda) - len(on_cpu)) <= 2 and on_cuda.xyxy.dtype == np.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_float16_is_the_default_and_agrees_with_float32(weights):
    x = np.random.default_rng(0).random((8, 3, 256, 320), dtype=np.float32)
    half = load_detector(weights, DetectorConfig(device="cuda"))
    single = load_detector(weights, DetectorConfig(device="cuda", precision="float32"))
    assert half.backend.dtype == torch.float16 and single.backend.dtype == torch.float32
    np.testing.assert_allclose(half.raw(x), single.raw(x), atol=0.25, rtol=2e-2)
