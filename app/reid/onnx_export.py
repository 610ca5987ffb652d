"""Export an embedder checkpoint to ONNX (float32, dynamic batch) for :class:`app.reid.embedder.OnnxEmbedder`.

The graph maps ``images`` ``(B, 3, h, w)`` normalised float RGB to ``features`` ``(B, dim)`` unit rows. The
architecture, input size, normalisation and the source checkpoint's sha256 ride along as ONNX metadata, so the
``.onnx`` file is usable on its own.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import warnings
from pathlib import Path

import torch

from app.reid.checkpoint import load_model

OPSET = 17
INPUT_NAME = "images"
OUTPUT_NAME = "features"


def export_onnx(checkpoint: Path, out: Path) -> Path:
    """Write the net of embedder checkpoint ``checkpoint`` as ONNX to ``out``; returns ``out``."""
    import onnx

    checkpoint, out = Path(checkpoint), Path(out)
    model, meta = load_model(checkpoint)
    sample = torch.zeros(1, 3, *meta.input_hw)
    with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer warnings
        exported = Path(folder) / "model.onnx"
        torch.onnx.export(
            model, (sample,), exported, dynamo=False, opset_version=OPSET,
            input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
        )  # fmt: skip
        graph = onnx.load_from_string(exported.read_bytes())
    properties = {
        "format": "traffic-job-embedder",
        "arch": meta.arch,
        "dim": str(meta.dim),
        "input_hw": json.dumps(list(meta.input_hw)),
        "mean": json.dumps(list(meta.mean)),
        "std": json.dumps(list(meta.std)),
        "source_sha256": hashlib.sha256(checkpoint.read_bytes()).hexdigest(),
    }
    for key, value in properties.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(graph.SerializeToString())
    return out
