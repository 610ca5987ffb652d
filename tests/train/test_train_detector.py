"""The training loop: checkpoints in the project's format, resume after an interruption, init from a checkpoint."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import pytest
import torch

import app.train.detector as training
from app.config import DetectorConfig
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.classmap import COCO_NAMES
from app.detect.detector import load_detector
from app.detect.model import build_model
from app.detect.weights_file import read_weights
from app.errors import WeightsError
from app.train.detector import STATE_FILE, train_detector
from app.train.init import PRIOR_OBJECTS_PER_640, load_matching_weights

QUICK = dict(model="yolov5n-aifi", batch=4, img_size=64, progress=False, max_batches=1)


def rows(path: Path) -> list[dict]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def test_train_writes_loadable_checkpoints_then_resumes_identically(tiny_dataset, tmp_path, monkeypatch):
    straight = tmp_path / "straight"
    train_detector(tiny_dataset, epochs=2, out_dir=straight, **QUICK)
    assert [r["epoch"] for r in rows(straight / "results.csv")] == ["1", "2"]
    for name in ("best.pt", "last.pt"):
        checkpoint = read_weights(straight / name)
        assert checkpoint.architecture == "yolov5n-aifi" and checkpoint.img_size == 64
        assert checkpoint.class_names == ("car", "bus", "truck", "van")
        assert {"ap50", "ap50_95", "epoch", "data"} <= set(checkpoint.metadata)
    detector = load_detector(straight / "last.pt", DetectorConfig(img_size=64, conf_threshold=0.001))
    assert detector.class_names == ("car", "bus", "truck", "van")
    state = torch.load(straight / STATE_FILE, map_location="cpu", weights_only=True)  # plain data only
    assert state["epoch"] == 1 and state["optimizer"]["state"] and state["ema_updates"] == 2

    # Interrupt a second run after its first epoch is saved, then resume it: it must end where the straight
    # run ended (data order and augmentation are seeded per epoch, optimizer and EMA state are restored).
    interrupted = tmp_path / "interrupted"
    real_write = training._write_results

    def crash_after_first_epoch(path, history):
        real_write(path, history)
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "_write_results", crash_after_first_epoch)
    with pytest.raises(KeyboardInterrupt):
        train_detector(tiny_dataset, epochs=2, out_dir=interrupted, **QUICK)
    monkeypatch.setattr(training, "_write_results", real_write)
    assert [r["epoch"] for r in rows(interrupted / "results.csv")] == ["1"]
    train_detector(tiny_dataset, epochs=2, out_dir=interrupted, resume=True, **QUICK)
    assert [r["epoch"] for r in rows(interrupted / "results.csv")] == ["1", "2"]
    ours = read_weights(interrupted / "last.pt").state_dict
    theirs = read_weights(straight / "last.pt").state_dict
    for key, value in theirs.items():
        torch.testing.assert_close(ours[key], value, rtol=1e-4, atol=1e-5, msg=key)


def test_resume_refuses_another_architecture_or_nothing(tiny_dataset, tmp_path):
    with pytest.raises(WeightsError, match="nothing to resume"):
        train_detector(tiny_dataset, epochs=1, out_dir=tmp_path, resume=True, **QUICK)
    train_detector(tiny_dataset, epochs=1, out_dir=tmp_path, **QUICK)
    with pytest.raises(WeightsError, match="asked to resume as yolov5n with"):
        train_detector(tiny_dataset, epochs=2, out_dir=tmp_path, resume=True, **{**QUICK, "model": "yolov5n"})


def test_resume_refuses_a_pickled_state_in_one_line(tiny_dataset, tmp_path):
    torch.save({"architecture": "yolov5n", "args": argparse.Namespace(epochs=3)}, tmp_path / "last_state.pt")
    with pytest.raises(WeightsError) as info:
        train_detector(tiny_dataset, epochs=1, out_dir=tmp_path, resume=True, **QUICK)
    message = str(info.value)
    assert "refused: it pickles Python objects" in message and "\n" not in message


def test_init_from_checkpoint_keeps_backbone_starts_aifi_fresh_and_skips_head(tmp_path):
    source = build_model("yolov5n", len(COCO_NAMES))
    with torch.no_grad():
        for p in source.parameters():
            p.add_(0.01)  # make it differ from any fresh initialisation
    path = tmp_path / "coco.pt"
    save_checkpoint(checkpoint_from_model(source, COCO_NAMES, 640), path)

    model = build_model("yolov5n-aifi", 4)
    report = load_matching_weights(model, path)
    assert any(k.startswith("layers.9.attn.") for k in report.fresh)  # AIFI: nothing to load
    assert all(k.startswith("layers.9.") for k in report.fresh)
    assert any(k.startswith("layers.9.cv1.") for k in report.unused)  # the checkpoint's SPPF
    assert set(report.shape_mismatch) == {f"layers.24.m.{i}.{p}" for i in range(3) for p in ("weight", "bias")}
    assert "AIFI" not in report.summary() and "layers.24" in report.summary()
    ours, theirs = model.state_dict(), source.state_dict()
    for key in (
        "layers.0.conv.weight",
        "layers.8.m.0.cv2.bn.running_var",
        "layers.23.cv3.conv.weight",
        "layers.24.anchors",
    ):
        assert torch.equal(ours[key], theirs[key])
    # the refitted head starts from the objectness prior, not from the checkpoint
    obj_bias = model.head.m[0].bias.view(3, -1)[:, 4]
    assert (obj_bias < torch.log(torch.tensor(PRIOR_OBJECTS_PER_640 / 80**2)) + 0.2).all()


def test_train_from_weights_runs(tiny_dataset, tmp_path):
    source = build_model("yolov5n", 4)
    path = tmp_path / "start.pt"
    save_checkpoint(checkpoint_from_model(source, ("car", "bus", "truck", "van"), 640), path)
    best = train_detector(tiny_dataset, weights=path, epochs=1, out_dir=tmp_path / "run", **QUICK)
    metadata = read_weights(best).metadata
    assert metadata["trained_from"] == "start.pt" and "loaded" in metadata["init"]


def test_init_from_official_yolov5n(shared_data):
    official = shared_data / "weights" / "yolov5n-coco" / "yolov5n.pt"
    if not official.is_file():
        pytest.skip(f"needs {official}")
    model = build_model("yolov5n-aifi", 4)
    report = load_matching_weights(model, official)
    assert report.loaded > 300
    assert all(k.startswith("layers.9.") for k in report.fresh)
    assert {k.rsplit(".", 1)[0] for k in report.shape_mismatch} == {f"layers.24.m.{i}" for i in range(3)}
    reference = read_weights(official).state_dict
    assert torch.equal(model.state_dict()["layers.4.m.0.cv1.conv.weight"], reference["layers.4.m.0.cv1.conv.weight"])
