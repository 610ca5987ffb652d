"""The type classifier's checkpoint (``classify train --out types.pt``): weights, classes, input size, metadata.

Two kinds, both format version 2 (version 1, the CNN alone, is still read): ``cnn``, the small network trained
from scratch on the crops (:mod:`app.classify.network`); ``detector-features``, a detector's weights (the
COCO-trained yolov5n a user imported) with a linear head on its features (:mod:`app.classify.features`). The
detector travels inside the file, so applying it needs nothing else. The head's width says which features it
learnt: class scores, size residuals and the detector's calls, or (files saved before the calls were features)
the first two only; both are applied as they were trained.

A plain dict of tensors, strings, numbers and lists, written atomically and read with ``torch.load(weights_only
=True)`` through :mod:`app.common.checkpoint_io`, as the detector and embedder checkpoints are, so loading never
runs code from the file. Anything else is a one-line :class:`WeightsError` naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from app import TRAINABLE_LABELS
from app.classify.features import CALL_FEATURES, SIZE_FEATURES, DetectorFeatures, LinearHead
from app.classify.network import TypeNet
from app.common.checkpoint_io import format_payload, load_format_checkpoint, save_plain_checkpoint
from app.detect.checkpoint import DetectorCheckpoint, checkpoint_payload, parse_checkpoint
from app.errors import WeightsError

FORMAT = "traffic-job-type-classifier"
FORMAT_VERSION = 2
KINDS = ("cnn", "detector-features")
_HEAD_FIELDS = ("mean", "scale", "weight", "bias")


@dataclass(frozen=True)
class TypeClassifierCheckpoint:
    """classes: output names in logit order (a subset of the trainable labels); input_size: crop side in pixels;
    width: the net's width argument; state_dict: its tensors (``cnn``; empty for ``detector-features``);
    metadata: plain values (label counts, held-out tracks as ``"video_id:track_id"`` strings, held-out confusion
    matrix, version); kind: one of :data:`KINDS`; margin: context cut around each box (share of its size);
    detector and head: the feature extractor's weights and the linear head (``detector-features`` only)."""

    classes: tuple[str, ...]
    input_size: int
    width: int
    state_dict: dict[str, torch.Tensor]
    metadata: dict[str, Any] = field(default_factory=dict)
    kind: str = "cnn"
    margin: float = 0.0
    detector: DetectorCheckpoint | None = None
    head: LinearHead | None = None

    @property
    def trained_tracks(self) -> frozenset[tuple[int, int]]:
        """``(video_id, track_id)`` of the labelled tracks it learnt from (``metadata["trained_tracks"]``, written
        ``"video_id:track_id"``; empty for a checkpoint made before it was recorded)."""
        pairs = (key.partition(":") for key in self.metadata.get("trained_tracks", ()))
        return frozenset((int(video), int(track)) for video, _, track in pairs)


def save_type_checkpoint(checkpoint: TypeClassifierCheckpoint, path: Path) -> Path:
    fields = {
        "classes": list(checkpoint.classes),
        "input_size": int(checkpoint.input_size),
        "width": int(checkpoint.width),
        "kind": checkpoint.kind,
        "margin": float(checkpoint.margin),
    }
    payload = format_payload(FORMAT, FORMAT_VERSION, fields, checkpoint.state_dict, checkpoint.metadata)
    if checkpoint.kind == "detector-features":
        detector, head = checkpoint.detector, checkpoint.head
        if detector is None or head is None:
            raise ValueError("a detector-features type classifier needs its detector and its head")
        payload["detector"] = checkpoint_payload(detector)
        payload["head"] = {name: torch.as_tensor(getattr(head, name)) for name in _HEAD_FIELDS}
    return save_plain_checkpoint(payload, path)


def read_type_checkpoint(path: Path) -> TypeClassifierCheckpoint:
    """Our type-classifier checkpoint from ``path``, either kind, every part checked (the one way such a file is
    read); WeightsError (one line, naming the file) for anything else."""
    path = Path(path)
    payload = load_format_checkpoint(path, FORMAT, (1, FORMAT_VERSION), "type classifier")
    try:
        kind = str(payload.get("kind", "cnn"))
        if kind not in KINDS:
            raise ValueError(f"kind {kind!r} is none of {', '.join(KINDS)}")
        detector = head = None
        if kind == "detector-features":
            detector = parse_checkpoint(payload["detector"], path)
            head = LinearHead(*(np.asarray(payload["head"][name].numpy(), np.float32) for name in _HEAD_FIELDS))
        checkpoint = TypeClassifierCheckpoint(
            classes=tuple(str(c) for c in payload["classes"]),
            input_size=int(payload["input_size"]),
            width=int(payload["width"]),
            state_dict=dict(payload["state_dict"]),
            metadata=dict(payload.get("metadata", {})),
            kind=kind,
            margin=float(payload.get("margin", 0.0)),
            detector=detector,
            head=head,
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise WeightsError(f"{path}: type classifier lacks or mangles a field ({type(exc).__name__}: {exc})") from None
    unknown = [c for c in checkpoint.classes if c not in TRAINABLE_LABELS]
    if len(checkpoint.classes) < 2 or unknown:
        raise WeightsError(
            f"{path}: classes {list(checkpoint.classes)} must be two or more of {', '.join(TRAINABLE_LABELS)}"
        )
    if head is not None and detector is not None:
        d = len(detector.class_names) + SIZE_FEATURES
        shapes = [a.shape for a in (head.mean, head.scale, head.weight, head.bias)]
        c = len(checkpoint.classes)
        if not any(shapes == [(n,), (n,), (n, c), (c,)] for n in (d, d + CALL_FEATURES)):
            raise WeightsError(f"{path}: type classifier head shapes {shapes} do not fit {d + CALL_FEATURES} "
                               f"features (or {d}, from before the detector's calls) and {c} classes")  # fmt: skip
    return checkpoint


def build_type_model(
    checkpoint: TypeClassifierCheckpoint, path: Path | str = "<checkpoint>"
) -> TypeNet | DetectorFeatures:
    """The network of ``checkpoint`` with its weights (the CNN, or the feature detector), in eval mode;
    WeightsError when they do not fit."""
    if checkpoint.kind == "detector-features":
        if checkpoint.detector is None:
            raise WeightsError(f"{path}: a detector-features type classifier without its detector")
        return DetectorFeatures.from_checkpoint(checkpoint.detector, path)
    model = TypeNet(len(checkpoint.classes), checkpoint.width)
    try:
        model.load_state_dict(checkpoint.state_dict, strict=True)
    except RuntimeError as exc:
        detail = " ".join(line.strip() for line in str(exc).strip().splitlines()[:2])[:300]
        raise WeightsError(f"{path}: weights do not fit the type classifier ({detail})") from None
    return model.eval()
