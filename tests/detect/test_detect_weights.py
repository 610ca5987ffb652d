"""Weights I/O: our checkpoint round trip, the official YOLOv5 importer, and the files it must refuse."""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from app import CLASS_NAMES
from app.config import DetectorConfig
from app.detect.backends import TorchBackend
from app.detect.blocks import Conv
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.decode import HeadGeometry, decode_all
from app.detect.detector import load_detector
from app.detect.model import build_model
from app.detect.onednn import onednn_available
from app.detect.onnx_export import export_onnx
from app.detect.weights_file import convert_weights, read_weights
from app.detect.yolov5_import import import_yolov5
from app.errors import WeightsError


def _vehicle_checkpoint(tmp_path: Path, arch: str = "yolov5n-aifi", names=CLASS_NAMES) -> tuple[Path, torch.nn.Module]:
    torch.manual_seed(1)
    model = build_model(arch, len(names))
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_var.uniform_(0.5, 2.0)
    path = tmp_path / f"{arch}.pt"
    save_checkpoint(checkpoint_from_model(model, names, 640, trained_on="nothing"), path)
    return path, model.eval()


def test_own_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    path, model = _vehicle_checkpoint(tmp_path)
    payload = torch.load(path, weights_only=True)  # plain data: loads without allowing any class
    assert payload["architecture"] == "yolov5n-aifi" and payload["class_names"] == list(CLASS_NAMES)
    assert payload["metadata"]["trained_on"] == "nothing"
    for key, tensor in model.state_dict().items():
        assert torch.equal(payload["state_dict"][key], tensor), key

    detector = load_detector(path, DetectorConfig(precision="float32", backend="torch"))
    in_memory = TorchBackend(copy.deepcopy(model), torch.device("cpu"), channels_last=True)
    x = np.random.default_rng(0).random((2, 3, 192, 256), dtype=np.float32)
    np.testing.assert_array_equal(detector.raw(x), in_memory.raw(x))
    assert detector.class_names == CLASS_NAMES
    assert len(detector.model_sha256) == 64


@pytest.mark.parametrize("channels_last, onednn", [(False, False), (True, False), (False, True), (True, True)])
def test_fast_paths_give_the_same_outputs(tmp_path, channels_last, onednn):
    _, model = _vehicle_checkpoint(tmp_path, "yolov5n")
    x = torch.rand(1, 3, 160, 224)
    with torch.inference_mode():
        plain = decode_all([m.numpy() for m in copy.deepcopy(model).fuse()(x)], HeadGeometry.of(model.head))
    backend = TorchBackend(model, torch.device("cpu"), channels_last, onednn)
    switched = [m.fast_forward is not None for m in backend.model.modules() if isinstance(m, Conv)]
    assert all(switched) if onednn and onednn_available() else not any(switched)
    np.testing.assert_allclose(backend.raw(x.numpy()), plain, atol=2e-3, rtol=1e-4)


def test_official_checkpoint_imports_as_yolov5n(yolov5n_pt):
    checkpoint = read_weights(yolov5n_pt)
    assert checkpoint.architecture == "yolov5n"
    assert len(checkpoint.class_names) == 80 and checkpoint.class_names[2] == "car"
    assert all(t.dtype in (torch.float32, torch.int64) for t in checkpoint.state_dict.values())
    anchors = checkpoint.state_dict["layers.24.anchors"]
    assert anchors[2, 2].tolist() == [373.0, 326.0]  # P5 anchors back in pixels
    assert set(checkpoint.state_dict) == set(build_model("yolov5n", 80).state_dict())


def test_imported_checkpoint_saved_in_our_format_loads_identically(yolov5n_pt, tmp_path):
    ours = tmp_path / "yolov5n-ours.pt"
    checkpoint = convert_weights(yolov5n_pt, ours)
    again = read_weights(ours)
    assert again.architecture == "yolov5n" and again.class_names == checkpoint.class_names
    assert again.metadata["source_sha256"] == checkpoint.metadata["source_sha256"]
    x = np.random.default_rng(0).random((1, 3, 128, 128), dtype=np.float32)
    a = load_detector(yolov5n_pt, DetectorConfig(), raw_classes=True).raw(x)
    b = load_detector(ours, DetectorConfig(), raw_classes=True).raw(x)
    np.testing.assert_array_equal(a, b)


class _RunsCode:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _zip_checkpoint(path: Path, payload: bytes) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("archive/data.pkl", payload)
        archive.writestr("archive/version", "3\n")
    return path


@pytest.mark.parametrize("load", [read_weights, import_yolov5])
def test_pickle_that_runs_code_is_refused(tmp_path, load):
    marker = tmp_path / "pwned"
    evil = pickle.dumps({"model": _RunsCode(marker)}, protocol=2)
    path = _zip_checkpoint(tmp_path / "evil.pt", evil)
    with pytest.raises(WeightsError, match="evil.pt") as info:
        load(path)
    assert "system" in str(info.value) and "\n" not in str(info.value)
    assert not marker.exists()


def test_pickle_calling_eval_is_refused(tmp_path):
    class CallsEval:
        def __reduce__(self):
            return eval, ("__import__('os').getcwd()",)

    path = _zip_checkpoint(tmp_path / "eval.pt", pickle.dumps(CallsEval(), protocol=2))
    refused = r"eval.pt: refused to load: global (__builtin__|builtins).eval is not allowed"
    with pytest.raises(WeightsError, match=refused):
        import_yolov5(path)


def test_missing_truncated_and_foreign_files_are_one_line_errors(tmp_path):
    own, _ = _vehicle_checkpoint(tmp_path, "yolov5n")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(own.read_bytes()[: own.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a checkpoint" * 100)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    for path, words in [
        (tmp_path / "missing.pt", "not found"),
        (truncated, "truncated"),
        (garbage, "not a PyTorch zip"),
        (foreign, "not a traffic-job detector checkpoint"),
    ]:
        with pytest.raises(WeightsError) as info:
            load_detector(path, DetectorConfig())
        message = str(info.value)
        assert message.startswith(str(path)) and words in message and "\n" not in message


def test_onnx_exports_without_our_head_geometry_are_one_line_errors(tmp_path):
    """A graph from an earlier traffic-job (boxes decoded inside, no anchors in its metadata) or from elsewhere."""
    own, _ = _vehicle_checkpoint(tmp_path, "yolov5n")
    graph = onnx.load(export_onnx(own, tmp_path / "ours.onnx", img_size=64))
    kept = [p for p in graph.metadata_props if p.key not in ("anchors", "strides", "nc")]
    del graph.metadata_props[:]
    graph.metadata_props.extend(kept)
    onnx.save(graph, tmp_path / "earlier.onnx")
    del graph.metadata_props[:]
    onnx.save(graph, tmp_path / "foreign.onnx")
    for name, words in (("earlier.onnx", "export it again with `traffic-job export-onnx`"),
                        ("foreign.onnx", "lacks traffic-job metadata")):  # fmt: skip
        with pytest.raises(WeightsError) as info:
            load_detector(tmp_path / name, DetectorConfig())
        message = str(info.value)
        assert message.startswith(str(tmp_path / name)) and words in message and "\n" not in message
    assert load_detector(tmp_path / "ours.onnx", DetectorConfig()).backend.geometry.strides == (8, 16, 32)


def test_wrong_architecture_is_refused(tmp_path):
    model = build_model("yolov5n", 4)
    path = tmp_path / "mislabelled.pt"
    save_checkpoint(dataclasses.replace(checkpoint_from_model(model, CLASS_NAMES), architecture="yolov5s"), path)
    with pytest.raises(WeightsError, match=r"mislabelled.pt: weights do not fit yolov5s: shape of layers.0.conv"):
        load_detector(path, DetectorConfig())


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("img_size", "abc", "img_size is 'abc'"),
        ("img_size", 10**9, "img_size is '1000000000'"),
        ("format_version", "9", "format_version is '9'"),
        ("metadata", [1, 2], "metadata is a list"),
    ],
)
def test_malformed_checkpoint_fields_are_one_line_errors(tmp_path, field, value, words):
    path = tmp_path / "odd.pt"
    save_checkpoint(checkpoint_from_model(build_model("yolov5n", 4), CLASS_NAMES), path)
    payload = torch.load(path, weights_only=True)
    payload[field] = value
    torch.save(payload, path)
    with pytest.raises(WeightsError, match=rf"odd\.pt: {words}"):
        read_weights(path)


def test_truncated_official_checkpoint_is_refused(yolov5n_pt, tmp_path):
    data = yolov5n_pt.read_bytes()
    for cut in (len(data) // 3, len(data) - 100):
        path = tmp_path / f"cut{cut}.pt"
        path.write_bytes(data[:cut])
        with pytest.raises(WeightsError, match=f"cut{cut}.pt"):
            read_weights(path)


def test_classes_that_do_not_map_to_vehicles_are_refused(tmp_path):
    path, _ = _vehicle_checkpoint(tmp_path, "yolov5n", names=("cat", "dog"))
    with pytest.raises(WeightsError, match=r"yolov5n.pt: none of the model's classes \(cat, dog\) maps to car"):
        load_detector(path, DetectorConfig())
    assert load_detector(path, DetectorConfig(), raw_classes=True).class_names == ("cat", "dog")
