"""A tiny training run learns identities: rank-1 on held-out identities rises well above chance."""

from __future__ import annotations

import pytest
import torch
from reid_builders import rectangle_identities

from app.config import ReidTrainConfig
from app.reid.checkpoint import read_checkpoint
from app.reid.dataset import query_gallery_split
from app.reid.embedder import TorchEmbedder, load_embedder
from app.reid.evaluate import evaluate_reid
from app.reid.losses import batch_hard_triplet_loss
from app.reid.resnet36 import ResNet36
from app.reid.train import augment, train_reid


def test_batch_hard_triplet_loss_values():
    f = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    ids = torch.tensor([0, 0, 1, 1])
    assert batch_hard_triplet_loss(f, ids, margin=0.3).item() == pytest.approx(0.0)  # d_pos 0, d_neg sqrt 2
    f_bad = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    assert batch_hard_triplet_loss(f_bad, ids, margin=0.3).item() == pytest.approx(2**0.5 + 0.3, abs=1e-5)
    assert batch_hard_triplet_loss(f, torch.tensor([0, 1, 2, 3])).item() == 0.0  # no positives at all


def test_augment_keeps_shape_and_content():
    x = torch.randn(6, 3, 16, 32)
    y = augment(x, torch.Generator().manual_seed(0))
    assert y.shape == x.shape and torch.isfinite(y).all()
    assert not torch.equal(x, y)


@pytest.fixture
def one_thread():
    """Training is many small ops: one thread is faster on a shared runner. Restored afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_tiny_training_beats_chance_and_untrained(tmp_path, one_thread):
    train = rectangle_identities(8, 16, seed=0)
    held_out = rectangle_identities(8, 8, seed=1)  # other colours: identities never seen in training
    query, gallery = query_gallery_split(held_out, queries_per_id=2)
    torch.manual_seed(0)
    untrained = evaluate_reid(TorchEmbedder(ResNet36(width=4, dim=32), (32, 64)), query, gallery)

    config = ReidTrainConfig(width=4, dim=32, epochs=6, p=8, k=4, lr=3e-3, progress=False)
    result = train_reid(train, config, tmp_path / "tiny.pt", validation=(query, gallery), data="rectangles")

    assert len(result.history) == 6
    first, last = result.history[0], result.history[-1]
    assert last["ce"] < first["ce"] and last["triplet"] < first["triplet"]
    chance = 1 / 8
    assert last["rank1"] >= 0.7 > chance * 4
    assert last["mAP"] > untrained["mAP"] + 0.15

    saved = read_checkpoint(result.checkpoint)
    assert saved.metadata["last_epoch"] == 6 and saved.metadata["data"] == "rectangles"
    assert saved.input_hw == (32, 64) and saved.metadata["train_identities"] == 8
    reloaded = evaluate_reid(load_embedder("resnet36", result.checkpoint), query, gallery)
    assert reloaded["rank1"] == pytest.approx(last["rank1"]) and reloaded["mAP"] == pytest.approx(last["mAP"])
