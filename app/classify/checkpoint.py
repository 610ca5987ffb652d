"""The type classifier's checkpoint (``classify train --out types.pt``): weights, classes, input size, metadata.

A plain dict of tensors, strings, numbers and lists, written atomically and read with ``torch.load(weights_only
=True)`` through :mod:`app.common.checkpoint_io`, as the detector and embedder checkpoints are, so loading never
runs code from the file. Anything else is a one-line :class:`WeightsError` naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from app import __version__
from app.classify.network import TypeNet
from app.common.checkpoint_io import load_format_checkpoint, save_plain_checkpoint
from app.errors import WeightsError
from app.store.labels import TRAINABLE_LABELS

FORMAT = "traffic-job-type-classifier"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class TypeClassifierCheckpoint:
    """classes: output names in logit order (a subset of the trainable labels); input_size: crop side in pixels;
    width: the net's width argument; state_dict: its tensors; metadata: plain values (label counts, held-out
    tracks as ``"video_id:track_id"`` strings, held-out confusion matrix, version)."""

    classes: tuple[str, ...]
    input_size: int
    width: int
    state_dict: dict[str, torch.Tensor]
    metadata: dict[str, Any] = field(default_factory=dict)


def save_type_checkpoint(checkpoint: TypeClassifierCheckpoint, path: Path) -> Path:
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "classes": list(checkpoint.classes),
        "input_size": int(checkpoint.input_size),
        "width": int(checkpoint.width),
        "state_dict": {k: v.detach().cpu().contiguous() for k, v in checkpoint.state_dict.items()},
        "metadata": {"traffic_job_version": __version__, **checkpoint.metadata},
    }
    return save_plain_checkpoint(payload, path)


def read_type_checkpoint(path: Path) -> TypeClassifierCheckpoint:
    """Our type-classifier checkpoint from ``path``; WeightsError (one line, naming the file) for anything else."""
    path = Path(path)
    payload = load_format_checkpoint(path, FORMAT, FORMAT_VERSION, "type classifier")
    try:
        checkpoint = TypeClassifierCheckpoint(
            classes=tuple(str(c) for c in payload["classes"]),
            input_size=int(payload["input_size"]),
            width=int(payload["width"]),
            state_dict=dict(payload["state_dict"]),
            metadata=dict(payload.get("metadata", {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsError(f"{path}: type classifier lacks or mangles a field ({type(exc).__name__}: {exc})") from None
    unknown = [c for c in checkpoint.classes if c not in TRAINABLE_LABELS]
    if len(checkpoint.classes) < 2 or unknown:
        raise WeightsError(f"{path}: classes {list(checkpoint.classes)} must be two or more of {', '.join(TRAINABLE_LABELS)}")
    return checkpoint


def build_type_model(checkpoint: TypeClassifierCheckpoint, path: Path | str = "<checkpoint>") -> TypeNet:
    """The network of ``checkpoint`` with its weights, in eval mode; WeightsError when they do not fit."""
    model = TypeNet(len(checkpoint.classes), checkpoint.width)
    try:
        model.load_state_dict(checkpoint.state_dict, strict=True)
    except RuntimeError as exc:
        detail = " ".join(line.strip() for line in str(exc).strip().splitlines()[:2])[:300]
        raise WeightsError(f"{path}: weights do not fit the type classifier ({detail})") from None
    return model.eval()
