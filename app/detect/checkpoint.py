"""traffic-job's own detector checkpoint: a state dict plus architecture, class names, input size and metadata.

Saved with ``torch.save`` as a plain dict of tensors, strings and numbers (through
:mod:`app.common.checkpoint_io`, as the embedder and type-classifier checkpoints are), and read back with
``torch.load(weights_only=True)``, so loading never runs code from the file.
:func:`app.detect.weights_file.read_weights` also accepts official YOLOv5 v6/v7 ``.pt`` files, through the
restricted importer in :mod:`app.detect.yolov5_import`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from app.common.checkpoint_io import format_payload, save_plain_checkpoint
from app.detect.architectures import ARCHITECTURES
from app.detect.model import YoloV5
from app.errors import WeightsError

FORMAT = "traffic-job-detector"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class DetectorCheckpoint:
    """architecture: a name in :data:`ARCHITECTURES`; class_names: the model's classes in index order;
    img_size: the long side of the input it was trained for; state_dict: unfused float tensors;
    metadata: str/int/float values (where it came from, when, which version)."""

    architecture: str
    class_names: tuple[str, ...]
    img_size: int
    state_dict: dict[str, torch.Tensor]
    metadata: dict[str, str | int | float] = field(default_factory=dict)


def checkpoint_payload(checkpoint: DetectorCheckpoint) -> dict:
    """The plain-data payload of ``checkpoint``, as :func:`save_checkpoint` writes it and :func:`parse_checkpoint`
    reads it (also inside a type classifier of kind ``detector-features``)."""
    fields = {
        "architecture": checkpoint.architecture,
        "class_names": list(checkpoint.class_names),
        "img_size": int(checkpoint.img_size),
    }
    return format_payload(FORMAT, FORMAT_VERSION, fields, checkpoint.state_dict, checkpoint.metadata)


def save_checkpoint(checkpoint: DetectorCheckpoint, path: Path) -> None:
    save_plain_checkpoint(checkpoint_payload(checkpoint), path)


def checkpoint_from_model(
    model: YoloV5, class_names: tuple[str, ...], img_size: int = 640, **metadata: str | int | float
) -> DetectorCheckpoint:
    """Wrap a (not fused) model's weights, e.g. at the end of training."""
    if len(class_names) != model.nc:
        raise ValueError(f"{len(class_names)} class names for a model with {model.nc} classes")
    return DetectorCheckpoint(model.name, tuple(class_names), img_size, dict(model.state_dict()), dict(metadata))


MAX_IMG_SIZE = 8192
"""Largest letterbox side a checkpoint may ask for (pixels)."""


def parse_checkpoint(payload: object, path: Path) -> DetectorCheckpoint:
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise WeightsError(f"{path}: not a traffic-job detector checkpoint (no '{FORMAT}' format tag)")
    version = payload.get("format_version", 0)
    if not isinstance(version, int) or isinstance(version, bool):
        raise WeightsError(f"{path}: format_version is {str(version)[:20]!r}, expected a whole number")
    if version > FORMAT_VERSION:
        raise WeightsError(f"{path}: checkpoint format {version} is newer than this traffic-job")
    arch = payload.get("architecture")
    if arch not in ARCHITECTURES:
        raise WeightsError(f"{path}: unknown architecture {arch!r} (known: {', '.join(ARCHITECTURES)})")
    names = tuple(str(n) for n in payload.get("class_names", ()))
    state = payload.get("state_dict")
    if not names or not isinstance(state, dict):
        raise WeightsError(f"{path}: checkpoint lacks class names or a state dict")
    img_size = payload.get("img_size", 640)
    if not isinstance(img_size, int) or isinstance(img_size, bool) or not 32 <= img_size <= MAX_IMG_SIZE:
        raise WeightsError(
            f"{path}: img_size is {str(img_size)[:20]!r}, expected a whole number of pixels from 32 to {MAX_IMG_SIZE}"
        )
    metadata = payload.get("metadata", {})
    if not isinstance(metadata, dict):
        raise WeightsError(f"{path}: metadata is a {type(metadata).__name__}, expected a mapping")
    return DetectorCheckpoint(arch, names, img_size, state, dict(metadata))


def build_model_from_checkpoint(checkpoint: DetectorCheckpoint, path: Path | str) -> YoloV5:
    """The model with the checkpoint's weights (eval mode, not fused). WeightsError when they do not fit."""
    model = YoloV5(checkpoint.architecture, len(checkpoint.class_names))
    expected = model.state_dict()
    missing = sorted(set(expected) - set(checkpoint.state_dict))
    unexpected = sorted(set(checkpoint.state_dict) - set(expected))
    wrong = [k for k in expected if k in checkpoint.state_dict and checkpoint.state_dict[k].shape != expected[k].shape]
    if missing or unexpected or wrong:
        detail = (
            f"missing {missing[:3]}"
            if missing
            else f"unexpected {unexpected[:3]}"
            if unexpected
            else f"shape of {wrong[0]} is {tuple(checkpoint.state_dict[wrong[0]].shape)}, "
            f"{checkpoint.architecture} needs {tuple(expected[wrong[0]].shape)}"
        )
        raise WeightsError(f"{path}: weights do not fit {checkpoint.architecture}: {detail}")
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in checkpoint.state_dict.items()})
    return model.eval()
