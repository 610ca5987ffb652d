"""Any detector weights file as a :class:`~app.detect.checkpoint.DetectorCheckpoint`: ours, or an official YOLOv5.

Our own format is read by :mod:`app.detect.checkpoint` (``torch.load(weights_only=True)``); a file that is not
plain data is an official YOLOv5 v6/v7 ``.pt`` and goes through the restricted unpickler of
:mod:`app.detect.yolov5_import`, which never runs code from the file.
"""

from __future__ import annotations

import pickle
from pathlib import Path

from app.common.checkpoint_io import load_plain_checkpoint
from app.detect.checkpoint import DetectorCheckpoint, build_model_from_checkpoint, parse_checkpoint, save_checkpoint
from app.detect.yolov5_import import import_yolov5


def read_weights(path: Path) -> DetectorCheckpoint:
    """Our checkpoint or an official YOLOv5 v6/v7 ``.pt``; WeightsError (one line, naming the file) otherwise."""
    path = Path(path)
    try:
        payload = load_plain_checkpoint(path)
    except pickle.UnpicklingError:
        # Not plain data: an official YOLOv5 file pickles its module tree. Never unpickled by torch itself.
        return import_yolov5(path)
    return parse_checkpoint(payload, path)


def convert_weights(source: Path, out: Path) -> DetectorCheckpoint:
    """``traffic-job detector import``: any readable weights file (e.g. an official YOLOv5 ``.pt``) -> ours."""
    checkpoint = read_weights(source)
    build_model_from_checkpoint(checkpoint, Path(source))  # refuse to write weights that do not fit
    save_checkpoint(checkpoint, out)
    return checkpoint
