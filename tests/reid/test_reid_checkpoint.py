"""Embedder checkpoints: round trip, and one-line WeightsErrors naming the file for every bad file."""

from __future__ import annotations

import dataclasses
import pickle

import pytest
import torch

from app.errors import ConfigError, WeightsError
from app.reid.checkpoint import (
    EmbedderCheckpoint,
    build_model,
    checkpoint_from_model,
    load_model,
    read_checkpoint,
    save_checkpoint,
)
from app.reid.deepsort_cnn import DeepSortCNN
from app.reid.embedder import load_embedder
from app.reid.resnet36 import ResNet36


@pytest.fixture(scope="module")
def small_resnet() -> ResNet36:
    net = ResNet36(width=4, dim=64)
    with torch.no_grad():  # make BN statistics non-trivial so a round trip has something to lose
        for module in net.modules():
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-0.1, 0.1)
                module.running_var.uniform_(0.5, 1.5)
    return net.eval()


def test_round_trip_keeps_architecture_and_outputs(small_resnet, tmp_path):
    checkpoint = checkpoint_from_model(small_resnet, (64, 128), source="unit test", epochs=3)
    path = save_checkpoint(checkpoint, tmp_path / "r.pt")
    assert not (tmp_path / "r.pt.partial").exists()
    loaded = read_checkpoint(path)
    assert (loaded.arch, loaded.width, loaded.dim, loaded.input_hw) == ("resnet36", 4, 64, (64, 128))
    assert loaded.metadata["source"] == "unit test" and loaded.metadata["epochs"] == 3
    assert "traffic_job_version" in loaded.metadata
    model, _ = load_model(path, expected_arch="resnet36")
    x = torch.randn(2, 3, 64, 128)
    with torch.no_grad():
        assert torch.equal(model(x), small_resnet(x))


def test_file_is_plain_data(small_resnet, tmp_path):
    path = save_checkpoint(checkpoint_from_model(small_resnet), tmp_path / "r.pt")
    payload = torch.load(path, weights_only=True)
    assert payload["format"] == "traffic-job-embedder" and payload["arch"] == "resnet36"


def one_line_naming(exc: pytest.ExceptionInfo, path) -> None:
    message = str(exc.value)
    assert str(path) in message and "\n" not in message


def test_missing_file(tmp_path):
    with pytest.raises(WeightsError) as exc:
        read_checkpoint(tmp_path / "nope.pt")
    one_line_naming(exc, tmp_path / "nope.pt")


def test_truncated_file(small_resnet, tmp_path):
    path = save_checkpoint(checkpoint_from_model(small_resnet), tmp_path / "r.pt")
    data = path.read_bytes()
    for cut in (len(data) // 2, 100):
        bad = tmp_path / f"cut{cut}.pt"
        bad.write_bytes(data[:cut])
        with pytest.raises(WeightsError) as exc:
            read_checkpoint(bad)
        one_line_naming(exc, bad)


def test_not_a_checkpoint(tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("hello")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    for path in (text, other):
        with pytest.raises(WeightsError) as exc:
            read_checkpoint(path)
        one_line_naming(exc, path)


class Gadget:
    pass


def test_pickled_code_is_refused(tmp_path):
    path = tmp_path / "code.pt"
    torch.save({"format": "traffic-job-embedder", "thing": Gadget()}, path, pickle_module=pickle)
    with pytest.raises(WeightsError) as exc:
        read_checkpoint(path)
    one_line_naming(exc, path)


def test_wrong_architecture(small_resnet, tmp_path):
    cnn = checkpoint_from_model(DeepSortCNN(width=4))
    mislabelled = save_checkpoint(dataclasses.replace(cnn, arch="resnet36"), tmp_path / "mislabelled.pt")
    with pytest.raises(WeightsError) as exc:
        load_model(mislabelled)
    one_line_naming(exc, mislabelled)
    assert "resnet36" in str(exc.value)

    real_cnn = save_checkpoint(cnn, tmp_path / "cnn.pt")
    with pytest.raises(WeightsError) as exc:
        load_embedder("resnet36", real_cnn)
    one_line_naming(exc, real_cnn)

    unknown = save_checkpoint(dataclasses.replace(cnn, arch="vit"), tmp_path / "vit.pt")
    with pytest.raises(WeightsError) as exc:
        read_checkpoint(unknown)
    one_line_naming(exc, unknown)


def test_normalisation_of_other_than_three_channels(small_resnet, tmp_path):
    checkpoint = checkpoint_from_model(small_resnet)
    path = save_checkpoint(dataclasses.replace(checkpoint, mean=(0.5, 0.5, 0.5, 0.5)), tmp_path / "rgba.pt")
    with pytest.raises(WeightsError, match="mangles") as exc:
        read_checkpoint(path)
    one_line_naming(exc, path)


def test_build_model_rejects_shape_mismatch(small_resnet):
    checkpoint = checkpoint_from_model(small_resnet)
    wider = dataclasses.replace(checkpoint, width=8)
    with pytest.raises(WeightsError, match="do not fit"):
        build_model(wider, "wider.pt")


def test_load_embedder_kinds(small_resnet, tmp_path):
    assert load_embedder("none", None) is None
    with pytest.raises(ConfigError, match="reid_weights"):
        load_embedder("resnet36", None)
    with pytest.raises(ConfigError):
        load_embedder("vgg", None)
    path = save_checkpoint(checkpoint_from_model(small_resnet), tmp_path / "r.pt")
    embedder = load_embedder("resnet36", path)
    assert embedder.dim == 64 and embedder.input_hw == (64, 128)
    assert isinstance(read_checkpoint(path), EmbedderCheckpoint)
