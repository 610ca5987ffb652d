"""ONNX Runtime on an exported detector graph (:mod:`app.detect.onnx_export`), without torch.

Same interface as :class:`app.detect.backends.TorchBackend`: a letterboxed batch ``(B, H, W, 3)`` uint8 BGR in,
the Detect head's raw map of each level out, decoded by :mod:`app.detect.decode` with the graph's ``geometry``.
A run whose detector runs here (``detector.backend`` auto on a CPU without bfloat16) and whose graph comes from the
cache (:mod:`app.detect.onnx_cache`) never imports torch.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app.detect.decode import HeadGeometry, decode_all

if TYPE_CHECKING:
    import torch


def default_threads() -> int:
    """ONNX Runtime's intra-op threads: torch's count where torch is loaded (a worker caps it to its share of the
    cores), else ``OMP_NUM_THREADS``, else 0 (ONNX Runtime's default: one per physical core, as torch's)."""
    torch = sys.modules.get("torch")
    if torch is not None:
        return torch.get_num_threads()
    try:
        return max(0, int(os.environ.get("OMP_NUM_THREADS", "0")))
    except ValueError:
        return 0


LANES = 2
"""Batches the session runs at once on a CPU, each on its share of the threads (:attr:`OnnxBackend.lanes`).

One batch on both threads of a 2-core CPU makes the two wait for each other at every layer, and for the tracker
and the decoder, which share the cores; two batches at once on one thread each do not. Measured 2026-12-24 on the
2-core AMD EPYC (AVX2): the graph alone 9 % faster (128 frames, 2.84-2.91 s against 3.14-3.21 s), a whole
``process`` of the saoyan clip 0.905 of the wall (median of 10 alternating pairs, each pair faster, 0.83-0.98).
The outputs are the same to the bit: one ONNX Runtime thread or several add each output in the same order."""


def cpu_threads(num_threads: int | None = None) -> int:
    """The threads the detector may use: ``num_threads``, else :func:`default_threads`, else the machine's CPUs
    (``os.cpu_count``, as the local executor counts them; ``sched_getaffinity`` exists on Linux only)."""
    return num_threads or default_threads() or os.cpu_count() or 1


class OnnxBackend:
    """An ONNX Runtime session on an exported graph (:mod:`app.detect.onnx_export`).

    ``lanes``: how many batches the caller runs at once from as many threads (ONNX Runtime's ``run`` may be called
    from several at once), each on ``threads // lanes`` ONNX Runtime threads; 1 with CUDA, or with fewer threads
    than lanes. :func:`app.job.video_pipeline.analyse_video` asks for :data:`LANES`."""

    name = "onnxruntime"

    def __init__(self, graph: bytes | Path, device: Any, num_threads: int | None = None, lanes: int = 1) -> None:
        """``device``: a ``torch.device`` or anything with its ``type`` (``cuda`` adds ONNX Runtime's CUDA provider
        where installed); ``num_threads`` default: :func:`default_threads` (0: ONNX Runtime's own choice)."""
        import onnxruntime as ort

        threads = cpu_threads(num_threads)
        self.lanes = lanes if device.type != "cuda" and threads >= lanes else 1
        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.intra_op_num_threads = threads // self.lanes if self.lanes > 1 else num_threads or default_threads()
        options.inter_op_num_threads = 1
        providers = ["CPUExecutionProvider"]
        if device.type == "cuda" and "CUDAExecutionProvider" in ort.get_available_providers():
            providers.insert(0, "CUDAExecutionProvider")
        source = str(graph) if isinstance(graph, Path) else graph
        self.session = ort.InferenceSession(source, options, providers=providers)
        self.input_name = self.session.get_inputs()[0].name
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        self.geometry = HeadGeometry.from_metadata(self.metadata) if "anchors" in self.metadata else None
        """None for a graph without the head's geometry: not ours, or exported when the graph decoded the boxes."""

    @property
    def dtype(self) -> torch.dtype:
        """The graph's arithmetic: ``torch.float32`` (exported float32; imports torch, which running needs not)."""
        import torch

        return torch.float32

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(json.loads(self.metadata["class_names"]))

    def __call__(self, batch: np.ndarray) -> list[np.ndarray]:
        x = np.ascontiguousarray(batch[..., ::-1].transpose(0, 3, 1, 2), dtype=np.float32)
        x /= 255.0
        return self.maps(x)

    def maps(self, inputs: np.ndarray) -> list[np.ndarray]:
        """``(B, 3, H, W)`` float32 network input (RGB in [0, 1]) -> the head's raw maps."""
        return self.session.run(None, {self.input_name: np.ascontiguousarray(inputs, np.float32)})

    def raw(self, inputs: np.ndarray) -> np.ndarray:
        """``(B, 3, H, W)`` float32 network input -> ``(B, N, 5 + nc)`` numpy."""
        if self.geometry is None:
            raise ValueError("this ONNX graph carries no Detect head geometry to decode its maps with")
        return decode_all(self.maps(inputs), self.geometry)
