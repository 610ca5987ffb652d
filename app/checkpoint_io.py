"""Reading torch checkpoint files safely: the checks the detector and the embedder checkpoints share."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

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
