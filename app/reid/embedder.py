"""Embedders the tracker plugs in (the :class:`app.track.embedder.Embedder` protocol): torch nets and ONNX files.

Both cut all boxes of a frame in one call (:func:`app.reid.crops.cut_crops`), normalise them as one batch and run
one forward pass (chunked only above ``max_batch`` crops), then L2-normalise the features.

Example::

    embedder = load_embedder("resnet36", Path("reid.pt"))        # or "cnn", "onnx:osnet.onnx", "none"
    features = embedder.embed(frame.image, detections.xyxy)     # (N, 512) float32, unit rows
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from app.errors import ConfigError, WeightsError
from app.reid.checkpoint import ARCHITECTURES, load_model
from app.reid.crops import IMAGENET_MEAN, IMAGENET_STD, crops_to_tensor, cut_crops, rgb_triple
from app.reid.network import ReidNet

ONNX_FORMAT_KEY = "format"
"""ONNX metadata key whose value ``traffic-job-embedder`` marks a file written by :func:`export_onnx`."""


def _l2_rows(features: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(features, axis=1, keepdims=True)
    return (features / np.maximum(norms, 1e-12)).astype(np.float32)


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """Run the block with ``threads`` intra-op torch threads (None: leave the setting), then restore it."""
    before = torch.get_num_threads()
    if threads is None or threads == before:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class TorchEmbedder:
    """A :class:`~app.reid.network.ReidNet` as an Embedder.

    model: the net (put in eval mode here). input_hw: (h, w) crop size, (64, 128) for vehicles (paper 5.1).
    mean/std: RGB normalisation the net was trained with. max_batch: crops per forward pass.
    threads: intra-op torch threads of the forward pass on the CPU (None: whatever torch is set to).
    channels_last: feed the net channels-last batches (None: on the CPU), the crops' own layout, which makes the
    CPU convolutions of these nets about 1.5x faster (``tests/benchmarks/reid_cost.py``).

    Why one thread by default: a frame's batch is a handful of small crops, so the forward is about a hundred
    small ops, and with two OpenMP threads each op ends in a barrier that waits for the slower thread. On a
    busy machine that thread is often descheduled, and the barrier waits out a scheduler slice: measured on the
    shared 2-core runner under load (load average 7), 8 crops through the demo ResNet36 took 99 ms (median)
    with 2 threads against 30 ms with one, and `traffic-job demo --reid resnet36` ran 15x slower than without
    ReID. The detector, whose convolutions are large, keeps its own thread setting.
    """

    def __init__(
        self,
        model: ReidNet,
        input_hw: tuple[int, int] = (64, 128),
        device: str = "cpu",
        mean: tuple[float, float, float] = IMAGENET_MEAN,
        std: tuple[float, float, float] = IMAGENET_STD,
        max_batch: int = 128,
        threads: int | None = 1,
        channels_last: bool | None = None,
    ) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.dim = int(model.dim)
        self.input_hw = (int(input_hw[0]), int(input_hw[1]))
        self.mean, self.std = rgb_triple(mean), rgb_triple(std)
        self.max_batch = max_batch
        self.threads = threads if self.device.type == "cpu" else None
        nhwc = self.device.type == "cpu" if channels_last is None else channels_last
        self._memory_format = torch.channels_last if nhwc else torch.contiguous_format

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        """(N, dim) float32 unit features of boxes ``xyxy`` (N, 4) cut from ``image`` (H, W, 3) uint8 BGR."""
        xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
        if len(xyxy) == 0:
            return np.zeros((0, self.dim), np.float32)
        return self.embed_crops(cut_crops(image, xyxy, self.input_hw))

    def embed_crops(self, crops: np.ndarray) -> np.ndarray:
        """(N, dim) float32 unit features of crops (N, h, w, 3) uint8 BGR already at ``input_hw``."""
        out = []
        with torch.inference_mode(), torch_threads(self.threads):
            for start in range(0, len(crops), self.max_batch):
                part = crops[start : start + self.max_batch]
                batch = crops_to_tensor(part, self.mean, self.std, self._memory_format).to(self.device)
                out.append(F.normalize(self.model(batch).float(), dim=1).cpu().numpy())
        return np.concatenate(out) if out else np.zeros((0, self.dim), np.float32)


class OnnxEmbedder:
    """An ONNX ReID model as an Embedder, run by ONNX Runtime on the CPU.

    The input name, crop size (h, w) and batch size come from the model's first input ``(B, 3, h, w)``; a fixed
    B (OSNet's file has B = 1) is served by running chunks of B crops, the last one padded. A file written by
    :func:`export_onnx` carries its normalisation as metadata; any other file (OSNet) gets ImageNet RGB
    normalisation. dim: the output's second axis. Outputs are L2-normalised here. threads: ONNX Runtime intra-op
    threads (None: its default, all cores); one by default for the reason :class:`TorchEmbedder` gives (on the
    loaded runner, 8 crops through the exported demo ResNet36: 41 ms best wall with one thread, 193 ms with two).
    """

    def __init__(self, path: Path, threads: int | None = 1) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise WeightsError(f"{self.path}: ONNX ReID model not found")
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for bad files
            raise WeightsError(f"{self.path}: not a loadable ONNX model ({type(exc).__name__})") from None
        model_input = self.session.get_inputs()[0]
        shape = list(model_input.shape)
        if len(shape) != 4 or shape[1] != 3 or not all(isinstance(v, int) for v in shape[2:]):
            raise WeightsError(f"{self.path}: expected an input (B, 3, h, w) with fixed h, w; got {shape}")
        self.input_name = model_input.name
        self.input_hw = (int(shape[2]), int(shape[3]))
        self.batch = shape[0] if isinstance(shape[0], int) and shape[0] > 0 else None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get(ONNX_FORMAT_KEY) == "traffic-job-embedder":
            self.mean = rgb_triple(json.loads(meta["mean"]))
            self.std = rgb_triple(json.loads(meta["std"]))
        else:
            self.mean, self.std = IMAGENET_MEAN, IMAGENET_STD
        out_shape = self.session.get_outputs()[0].shape
        if len(out_shape) == 2 and isinstance(out_shape[1], int):
            self.dim = int(out_shape[1])
        else:
            probe = np.zeros((self.batch or 1, 3, *self.input_hw), np.float32)
            self.dim = int(self.session.run(None, {self.input_name: probe})[0].reshape(len(probe), -1).shape[1])

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        """(N, dim) float32 unit features of boxes ``xyxy`` (N, 4) cut from ``image`` (H, W, 3) uint8 BGR."""
        xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
        if len(xyxy) == 0:
            return np.zeros((0, self.dim), np.float32)
        batch = crops_to_tensor(cut_crops(image, xyxy, self.input_hw), self.mean, self.std).numpy()
        n = len(batch)
        if self.batch is None:
            return _l2_rows(self.session.run(None, {self.input_name: batch})[0].reshape(n, -1))
        pad = (-n) % self.batch
        if pad:
            batch = np.concatenate([batch, np.zeros((pad, *batch.shape[1:]), np.float32)])
        chunks = [
            self.session.run(None, {self.input_name: batch[s : s + self.batch]})[0].reshape(self.batch, -1)
            for s in range(0, len(batch), self.batch)
        ]
        return _l2_rows(np.concatenate(chunks)[:n])


def load_embedder(kind: str, weights: Path | None, device: str = "cpu") -> TorchEmbedder | OnnxEmbedder | None:
    """The embedder ``tracker.reid`` names: ``none`` -> None (motion only), ``cnn`` / ``resnet36`` -> the
    checkpoint ``weights`` (required, and must hold that architecture), ``onnx:PATH`` -> the ONNX file PATH
    (``onnx:`` alone takes ``weights``). ConfigError for an unknown kind or missing weights, WeightsError for a
    bad file."""
    if kind == "none":
        return None
    if kind in ARCHITECTURES:
        if weights is None:
            raise ConfigError(f"tracker.reid = {kind} needs tracker.reid_weights (a traffic-job embedder checkpoint)")
        model, checkpoint = load_model(Path(weights), expected_arch=kind)
        return TorchEmbedder(model, checkpoint.input_hw, device, checkpoint.mean, checkpoint.std)
    if kind.startswith("onnx:"):
        path = kind[len("onnx:") :] or weights
        if not path:
            raise ConfigError("tracker.reid = onnx: needs a path (onnx:PATH) or tracker.reid_weights")
        return OnnxEmbedder(Path(path))
    raise ConfigError(f"tracker.reid: {kind!r} must be none, {', '.join(ARCHITECTURES)} or onnx:PATH")
