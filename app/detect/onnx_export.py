"""Export a detector to ONNX (fused, float32) with dynamic batch, height and width, for ONNX Runtime.

The graph maps ``images`` ``(B, 3, H, W)`` float RGB in [0, 1] (H, W multiples of 32) to the Detect head's raw
map of each level, ``level0``, ``level1``, ... ``(B, na * (5 + nc), H / stride, W / stride)``; the boxes are
decoded outside the graph (:mod:`app.detect.decode`), for the rows above the confidence threshold only. The
model's architecture, class names, input size, head geometry (anchors, strides) and the sha256 of the weights
it came from ride along as ONNX metadata, so an ``.onnx`` file is loadable on its own.
"""

from __future__ import annotations

import json
import tempfile
import warnings
from pathlib import Path

import torch

from app.common.files import file_sha256
from app.detect.checkpoint import build_model_from_checkpoint
from app.detect.decode import HeadGeometry
from app.detect.model import YoloV5
from app.detect.weights_file import read_weights

OPSET = 17
INPUT_NAME = "images"


def export_model_onnx(model: YoloV5, img_size: int, metadata: dict[str, str]) -> bytes:
    """The serialised ONNX graph of a fused model, with ``metadata`` and the head's geometry as string metadata
    properties."""
    import onnx

    model = model.eval()
    sample = torch.zeros(1, 3, img_size, img_size)
    outputs = [f"level{i}" for i in range(model.head.nl)]
    axes = {INPUT_NAME: {0: "batch", 2: "height", 3: "width"}}
    axes.update({name: {0: "batch", 2: f"{name}_height", 3: f"{name}_width"} for name in outputs})
    with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer warnings
        exported = Path(folder) / "model.onnx"
        torch.onnx.export(
            model, (sample,), exported, dynamo=False, opset_version=OPSET,
            input_names=[INPUT_NAME], output_names=outputs, dynamic_axes=axes,
        )  # fmt: skip
        graph = onnx.load_from_string(exported.read_bytes())
    for key, value in {**metadata, **HeadGeometry.of(model.head).to_metadata()}.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    return graph.SerializeToString()


def onnx_metadata(architecture: str, class_names: tuple[str, ...], img_size: int, source_sha256: str) -> dict[str, str]:
    return {
        "format": "traffic-job-detector",
        "architecture": architecture,
        "class_names": json.dumps(list(class_names)),
        "img_size": str(img_size),
        "source_sha256": source_sha256,
    }


def export_onnx(weights: Path, out_path: Path, img_size: int = 640) -> Path:
    """Export the weights file (our checkpoint or an official YOLOv5 ``.pt``) to ``out_path``; returns it."""
    weights, out_path = Path(weights), Path(out_path)
    checkpoint = read_weights(weights)
    model = build_model_from_checkpoint(checkpoint, weights).fuse()
    meta = onnx_metadata(checkpoint.architecture, checkpoint.class_names, img_size, file_sha256(weights))
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_bytes(export_model_onnx(model, img_size, meta))
    return out_path
