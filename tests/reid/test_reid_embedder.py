"""Embedders against the tracker's protocol: torch nets, their ONNX export, and the shared OSNet ONNX file."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.config import AppearanceConfig, LifecycleConfig, TrackerConfig
from app.errors import WeightsError
from app.reid.checkpoint import checkpoint_from_model, save_checkpoint
from app.reid.embedder import OnnxEmbedder, TorchEmbedder, load_embedder
from app.reid.onnx_export import export_onnx
from app.reid.resnet36 import ResNet36
from app.track.embedder import Embedder
from app.track.tracker import Tracker
from app.values import Detections

OSNET = "weights/osnet-x0_25-msmt17/osnet_x0_25_msmt17.onnx"


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    """(240, 320, 3) frame with three differently coloured blocks on noise."""
    rng = np.random.default_rng(1)
    image = rng.integers(0, 60, (240, 320, 3), dtype=np.uint8)
    image[20:60, 10:90] = (0, 0, 220)
    image[100:150, 120:230] = (0, 200, 0)
    image[180:230, 200:310] = (200, 100, 0)
    return image


BOXES = np.array([[10, 20, 90, 60], [120, 100, 230, 150], [200, 180, 310, 230]], np.float32)


@pytest.fixture(scope="module")
def torch_embedder() -> TorchEmbedder:
    torch.manual_seed(0)
    return TorchEmbedder(ResNet36(width=4, dim=64))


def test_torch_embedder_is_an_embedder(torch_embedder, frame):
    assert isinstance(torch_embedder, Embedder)
    features = torch_embedder.embed(frame, BOXES)
    assert features.shape == (3, 64) and features.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-5)
    assert torch_embedder.embed(frame, np.zeros((0, 4))).shape == (0, 64)


def test_batch_equals_one_by_one(torch_embedder, frame):
    together = torch_embedder.embed(frame, BOXES)
    alone = np.concatenate([torch_embedder.embed(frame, box[None]) for box in BOXES])
    np.testing.assert_allclose(together, alone, atol=1e-5)
    chunked = TorchEmbedder(torch_embedder.model, max_batch=2).embed(frame, BOXES)
    np.testing.assert_allclose(together, chunked, atol=1e-5)


def test_tracker_accepts_torch_embedder(torch_embedder, frame):
    tracker = Tracker(
        TrackerConfig(lifecycle=LifecycleConfig(n_init=1), appearance=AppearanceConfig(appearance_weight_z=0.5)),
        embedder=torch_embedder,
    )
    dets = Detections.from_arrays(BOXES, np.full(3, 0.9), np.zeros(3))
    for f in range(3):
        tracker.update(dets, f, f / 10.0, frame)
    points, _ = tracker.finish()
    assert len(np.unique(points.track_id)) == 3


def test_onnx_export_matches_torch(torch_embedder, frame, tmp_path):
    checkpoint = save_checkpoint(checkpoint_from_model(torch_embedder.model), tmp_path / "r.pt")
    onnx_path = export_onnx(checkpoint, tmp_path / "r.onnx")
    onnx_embedder = load_embedder(f"onnx:{onnx_path}", None)
    assert isinstance(onnx_embedder, OnnxEmbedder) and isinstance(onnx_embedder, Embedder)
    assert onnx_embedder.dim == 64 and onnx_embedder.input_hw == (64, 128)
    assert onnx_embedder.batch is None  # dynamic batch: one run per frame
    np.testing.assert_allclose(onnx_embedder.embed(frame, BOXES), torch_embedder.embed(frame, BOXES), atol=1e-4)


def test_bad_onnx_file(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(WeightsError, match="bad.onnx"):
        OnnxEmbedder(bad)
    with pytest.raises(WeightsError, match="missing.onnx"):
        OnnxEmbedder(tmp_path / "missing.onnx")


def test_osnet_onnx_embeds(shared_data, frame):
    embedder = load_embedder(f"onnx:{shared_data / OSNET}", None)
    assert embedder.input_name == "images"
    assert embedder.input_hw == (256, 128) and embedder.dim == 512 and embedder.batch == 1
    features = embedder.embed(frame, BOXES)
    assert features.shape == (3, 512)
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-5)
    again = embedder.embed(frame, BOXES[[2, 0]])
    np.testing.assert_allclose(again, features[[2, 0]], atol=1e-5)  # padding/chunking does not leak
    similarity = features @ features.T
    assert similarity[0, 1] < 0.999 and similarity[1, 2] < 0.999
