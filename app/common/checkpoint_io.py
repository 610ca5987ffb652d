"""Torch checkpoint files, written atomically and read safely: what the detector, embedder and type-classifier
checkpoints share (their payload's frame: format tag, version, tensors, metadata; the atomic write; the safe read)."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from app import __version__
from app.errors import WeightsError


def load_plain_checkpoint(path: Path, what: str = "weights") -> Any:
    """``torch.load(weights_only=True)`` of ``path`` after checking it is a readable torch zip.

    Raises WeightsError (one line naming the file) for a missing, truncated or corrupt file. A file that pickles
    more than plain data raises ``pickle.UnpicklingError`` for the caller to refuse or route to a safe importer.
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: {what} file not found")
    if not zipfile.is_zipfile(path):
        raise WeightsError(f"{path}: not a PyTorch zip checkpoint (truncated, or not a weights file)")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise
    except Exception as exc:  # zip entries missing or corrupt, CRC errors, short reads
        raise WeightsError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None


def save_plain_checkpoint(payload: dict[str, Any], path: Path) -> Path:
    """``torch.save`` a plain-data ``payload`` to ``path`` through a ``.partial`` file, so a crash never leaves
    a truncated checkpoint under the real name (nor a ``.partial`` one when saving fails); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    try:
        torch.save(payload, partial)
        partial.replace(path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return path


def format_payload(
    fmt: str, version: int, fields: dict[str, Any], state_dict: dict[str, torch.Tensor], metadata: dict[str, Any]
) -> dict[str, Any]:
    """The plain-data payload of one of this project's checkpoint formats: the format tag ``fmt`` and its
    ``version``, the format's own ``fields``, ``state_dict`` as contiguous CPU tensors and ``metadata`` headed by
    the traffic-job version that wrote it."""
    return {
        "format": fmt,
        "format_version": version,
        **fields,
        "state_dict": {k: v.detach().cpu().contiguous() for k, v in state_dict.items()},
        "metadata": {"traffic_job_version": __version__, **metadata},
    }


def load_format_checkpoint(path: Path, fmt: str, versions: tuple[int, ...], what: str) -> dict[str, Any]:
    """The plain-data payload of one of this project's checkpoint formats: ``payload["format"] == fmt`` and
    ``payload["format_version"]`` one of ``versions``; a WeightsError naming ``path`` and ``what`` (e.g. "embedder
    checkpoint") for pickled code, another format or another version."""
    path = Path(path)
    try:
        payload = load_plain_checkpoint(path, what)
    except pickle.UnpicklingError:
        raise WeightsError(f"{path}: holds pickled code, not a plain traffic-job {what}") from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise WeightsError(f"{path}: not a traffic-job {what} (no format '{fmt}')")
    if payload.get("format_version") not in versions:
        expected = " or ".join(str(v) for v in versions)
        raise WeightsError(f"{path}: {what} version {payload.get('format_version')}, expected {expected}")
    return payload
