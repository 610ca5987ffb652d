"""A look at a detector weights file that needs no torch: is it there, readable, and of a kind we load?

``process`` runs it before anything else, so a missing, truncated or foreign weights file is a configuration error
(exit 2) even on a run whose videos are all done and never load the model; the model itself is loaded
(:func:`app.detect.detector.load_detector`, which checks everything) only when some video needs it.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from app.errors import WeightsError


def check_weights_file(path: Path) -> None:
    """WeightsError (one line naming the file) unless ``path`` is a readable PyTorch zip checkpoint (ours or an
    official YOLOv5 ``.pt``) or a non-empty ``.onnx`` file. Reads the zip's directory only (milliseconds)."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    try:
        with path.open("rb") as handle:
            head = handle.read(1)
    except OSError as exc:
        raise WeightsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if path.suffix == ".onnx":
        if not head:
            raise WeightsError(f"{path}: empty ONNX file")
        return
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError):
        raise WeightsError(f"{path}: not a PyTorch zip checkpoint (truncated, or not a weights file)") from None
    if not any(name == "data.pkl" or name.endswith("/data.pkl") for name in names):
        raise WeightsError(f"{path}: a zip file without a PyTorch checkpoint in it (no data.pkl)")
