"""The ONNX export on disk (app.detect.onnx_cache): a second load takes the stored graph and detects the same, a
change of weights or settings exports anew, two processes export once, a damaged file is rebuilt, and a cache
folder that cannot be written is no error."""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import app.detect.detector as detector_module
import app.detect.onnx_export
from app.config import DetectorConfig
from app.detect import onnx_cache
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.detector import load_detector
from app.detect.model import build_model
from app.detect.onnx_cache import cached_graph, export_key

ONNX = DetectorConfig(backend="onnx")


@pytest.fixture()
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("TRAFFIC_JOB_CACHE_DIR", str(folder))
    monkeypatch.setattr(detector_module, "_EXPORTS", {})  # this process's own copies: test the disk alone
    return folder


def tiny_weights(path: Path, seed: int) -> Path:
    torch.manual_seed(seed)
    save_checkpoint(checkpoint_from_model(build_model("yolov5n", 4), ("car", "bus", "truck", "van")), path)
    return path


def graphs(cache: Path) -> list[Path]:
    return sorted((cache / "onnx").glob("*.onnx"))


def test_a_second_load_takes_the_stored_graph_and_detects_the_same(cache, tmp_path, monkeypatch):
    weights = tiny_weights(tmp_path / "tiny.pt", 5)
    x = np.random.default_rng(2).random((1, 3, 128, 160), dtype=np.float32)
    exported = load_detector(weights, ONNX)
    assert len(graphs(cache)) == 1
    detector_module._EXPORTS.clear()

    def no_export(*args, **kwargs):
        raise AssertionError("exported again although the graph is on disk")

    monkeypatch.setattr(app.detect.onnx_export, "export_model_onnx", no_export)
    cached = load_detector(weights, ONNX)
    assert cached.backend.name == "onnxruntime" and cached.class_names == exported.class_names
    assert cached.config.img_size == exported.config.img_size and cached.model_sha256 == exported.model_sha256
    np.testing.assert_array_equal(cached.raw(x), exported.raw(x))


def test_other_weights_or_settings_are_other_graphs(cache, tmp_path):
    first, second = tiny_weights(tmp_path / "a.pt", 5), tiny_weights(tmp_path / "b.pt", 6)
    load_detector(first, ONNX)
    load_detector(first, ONNX)
    assert len(graphs(cache)) == 1
    load_detector(second, ONNX)
    load_detector(first, DetectorConfig(backend="onnx", img_size=320))
    assert len(graphs(cache)) == 3
    keys = {export_key("a" * 64, None), export_key("b" * 64, None), export_key("a" * 64, 320)}
    assert len(keys) == 3 and export_key("a" * 64, None) == export_key("a" * 64, None)


def _slow_export(folder: str, log: str) -> bytes:
    def export() -> bytes:
        with open(log, "a") as out:
            out.write("export\n")
        time.sleep(0.5)
        return b"graph bytes"

    return cached_graph("k" * 64, export, Path(folder))


def test_two_processes_asking_at_once_export_once(tmp_path):
    log = tmp_path / "exports.log"
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        results = pool.starmap(_slow_export, [(str(tmp_path / "onnx"), str(log))] * 2)
    assert results == [b"graph bytes"] * 2
    assert log.read_text() == "export\n"
    assert [p.name.split(".")[0] for p in (tmp_path / "onnx").glob("*.onnx")] == ["k" * 64]
    assert not list((tmp_path / "onnx").glob(".*.tmp"))


def test_a_truncated_graph_is_exported_again(cache, tmp_path):
    weights = tiny_weights(tmp_path / "tiny.pt", 5)
    x = np.random.default_rng(3).random((1, 3, 128, 128), dtype=np.float32)
    expected = load_detector(weights, ONNX).raw(x)
    (stored,) = graphs(cache)
    whole = stored.read_bytes()
    stored.write_bytes(whole[: len(whole) // 2])
    detector_module._EXPORTS.clear()
    np.testing.assert_array_equal(load_detector(weights, ONNX).raw(x), expected)
    (rebuilt,) = graphs(cache)
    assert rebuilt.name == stored.name and rebuilt.read_bytes() == whole


def test_a_cache_folder_that_cannot_be_written_exports_in_memory(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("TRAFFIC_JOB_CACHE_DIR", str(blocker))
    assert onnx_cache.cache_dir() == blocker
    assert cached_graph("k" * 64, lambda: b"graph") == b"graph"


def test_the_cache_folder_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("TRAFFIC_JOB_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert onnx_cache.cache_dir() == tmp_path / "xdg" / "traffic-job"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert onnx_cache.cache_dir() == Path.home() / ".cache" / "traffic-job"


def _age(path: Path, days: float) -> None:
    old = time.time() - days * 86400
    os.utime(path, (old, old))


def test_a_use_keeps_a_graph_and_an_export_deletes_the_ones_unused_for_a_month(tmp_path):
    folder = tmp_path / "onnx"
    cached_graph("a" * 64, lambda: b"graph a", folder)
    cached_graph("b" * 64, lambda: b"graph b", folder)
    (stale_a,) = folder.glob("a*.onnx")
    (unused_b,) = folder.glob("b*.onnx")
    leftover, fresh_leftover = folder / ".c.old.tmp", folder / ".c.new.tmp"
    leftover.write_bytes(b"half")
    fresh_leftover.write_bytes(b"half")
    for path, days in ((stale_a, 40), (unused_b, 40), (leftover, 2)):
        _age(path, days)

    def never() -> bytes:
        raise AssertionError("the stored graph was exported again")

    assert cached_graph("a" * 64, never, folder) == b"graph a"  # used: its mtime is now
    assert time.time() - stale_a.stat().st_mtime < 60
    assert cached_graph("c" * 64, lambda: b"graph c", folder) == b"graph c"  # a new export prunes
    assert stale_a.exists() and not unused_b.exists()
    assert not leftover.exists() and fresh_leftover.exists()
    assert (folder / f"{'b' * 64}.lock").exists()  # locks stay: another process may hold one
    assert cached_graph("b" * 64, lambda: b"graph b again", folder) == b"graph b again"
