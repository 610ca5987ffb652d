"""traffic-job's embedder checkpoint: a state dict plus architecture, its arguments, input size, feature length,
input normalisation and metadata.

Saved with ``torch.save`` as a plain dict of tensors, strings, numbers and lists (written to a ``.partial`` file,
then renamed, so a crash never leaves half a checkpoint under the real name) and read back with
``torch.load(weights_only=True)``, so loading never runs code from the file. A file that is missing,
truncated, not ours, or of an architecture that does not match its weights is a :class:`WeightsError` of one
line naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from app.common.checkpoint_io import format_payload, load_format_checkpoint, save_plain_checkpoint
from app.errors import WeightsError
from app.reid.crops import IMAGENET_MEAN, IMAGENET_STD, rgb_triple
from app.reid.deepsort_cnn import DeepSortCNN
from app.reid.network import ReidNet, ReidNetClass
from app.reid.resnet36 import ResNet36

FORMAT = "traffic-job-embedder"
FORMAT_VERSION = 1

ARCHITECTURES: dict[str, ReidNetClass] = {"resnet36": ResNet36, "cnn": DeepSortCNN}
"""Architecture name (as in ``tracker.reid``) -> network class; its constructor takes ``width`` and ``dim``."""


@dataclass(frozen=True)
class EmbedderCheckpoint:
    """arch: a name in :data:`ARCHITECTURES`; width: the net's width argument; dim: feature length;
    input_hw: (height, width) of the crops it was trained on; mean/std: RGB input normalisation (0..1 scale);
    state_dict: float tensors of the net (no classifier); metadata: str/int/float values (training data,
    epoch, losses, version)."""

    arch: str
    width: int
    dim: int
    input_hw: tuple[int, int]
    state_dict: dict[str, torch.Tensor]
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    metadata: dict[str, str | int | float] = field(default_factory=dict)


def checkpoint_from_model(
    model: ReidNet, input_hw: tuple[int, int] = (64, 128), **metadata: str | int | float
) -> EmbedderCheckpoint:
    """Wrap a network's weights (e.g. at the end of an epoch); ``model`` must be a class of ARCHITECTURES."""
    arch = getattr(model, "arch", None)
    if arch not in ARCHITECTURES:
        raise ValueError(f"{type(model).__name__} is not a checkpointable architecture ({', '.join(ARCHITECTURES)})")
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    height, width = input_hw
    return EmbedderCheckpoint(arch, model.width, model.dim, (int(height), int(width)), state, metadata=dict(metadata))


def save_checkpoint(checkpoint: EmbedderCheckpoint, path: Path) -> Path:
    """Write ``checkpoint`` to ``path`` atomically; returns the path."""
    fields = {
        "arch": checkpoint.arch,
        "width": int(checkpoint.width),
        "dim": int(checkpoint.dim),
        "input_hw": [int(v) for v in checkpoint.input_hw],
        "mean": [float(v) for v in checkpoint.mean],
        "std": [float(v) for v in checkpoint.std],
    }
    payload = format_payload(FORMAT, FORMAT_VERSION, fields, checkpoint.state_dict, checkpoint.metadata)
    return save_plain_checkpoint(payload, path)


def read_checkpoint(path: Path) -> EmbedderCheckpoint:
    """Our embedder checkpoint from ``path``; WeightsError (one line, naming the file) for anything else."""
    path = Path(path)
    payload = load_format_checkpoint(path, FORMAT, (FORMAT_VERSION,), "embedder checkpoint")
    try:
        checkpoint = EmbedderCheckpoint(
            arch=str(payload["arch"]),
            width=int(payload["width"]),
            dim=int(payload["dim"]),
            input_hw=(int(payload["input_hw"][0]), int(payload["input_hw"][1])),
            state_dict=dict(payload["state_dict"]),
            mean=rgb_triple(payload["mean"]),
            std=rgb_triple(payload["std"]),
            metadata=dict(payload.get("metadata", {})),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        problem = f"{type(exc).__name__}: {exc}"
        raise WeightsError(f"{path}: embedder checkpoint lacks or mangles a field ({problem})") from None
    if checkpoint.arch not in ARCHITECTURES:
        raise WeightsError(f"{path}: unknown ReID architecture {checkpoint.arch!r} (known: {', '.join(ARCHITECTURES)})")
    return checkpoint


def build_model(checkpoint: EmbedderCheckpoint, path: Path | str = "<checkpoint>") -> ReidNet:
    """The network of ``checkpoint`` with its weights loaded, in eval mode.

    WeightsError naming ``path`` when the weights do not fit the architecture (missing, extra or mis-shaped
    tensors), e.g. a ``cnn`` file labelled ``resnet36``.
    """
    model = ARCHITECTURES[checkpoint.arch](width=checkpoint.width, dim=checkpoint.dim)
    try:
        model.load_state_dict(checkpoint.state_dict, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        detail = " ".join(line.strip() for line in first[:2])[:300]
        raise WeightsError(f"{path}: weights do not fit architecture {checkpoint.arch!r} ({detail})") from None
    return model.eval()


def load_model(path: Path, expected_arch: str | None = None) -> tuple[ReidNet, EmbedderCheckpoint]:
    """Read ``path`` and build its network; WeightsError if ``expected_arch`` is given and differs."""
    checkpoint = read_checkpoint(path)
    if expected_arch is not None and checkpoint.arch != expected_arch:
        raise WeightsError(f"{path}: holds a {checkpoint.arch!r} embedder, expected {expected_arch!r}")
    return build_model(checkpoint, path), checkpoint
