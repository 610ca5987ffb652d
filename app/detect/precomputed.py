"""Detections read from MOTChallenge det files instead of running a detector (``process --detections``).

The file for a video is found in the detections folder by the video's stem: ``<stem>.txt``, ``<stem>.det.txt``
or ``<stem>.<anything>.det.txt`` (as the reference files ``video.yolov5n.det.txt`` are named).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from app.errors import InputFormatError
from app.motfile import read_mot
from app.types import Detections, Frame


def find_detection_file(folder: Path, video: Path) -> Path:
    """The det file of ``video`` in ``folder`` (or ``folder`` itself when it is a file)."""
    if folder.is_file():
        return folder
    stem = video.stem
    candidates = [folder / f"{stem}.txt", folder / f"{stem}.det.txt", *sorted(folder.glob(f"{stem}.*.det.txt"))]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise InputFormatError(f"{video}: no detections file {stem}.txt or {stem}[.*].det.txt in {folder}")


class PrecomputedDetections:
    """Detections of one video from its det file, served per frame (frames in the file are 1-based)."""

    def __init__(self, path: Path) -> None:
        rows = read_mot(path)
        self.path = path
        self.model_sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
        order = np.argsort(rows.frame, kind="stable")
        self._frame = rows.frame[order]
        self._xyxy = rows.xyxy[order].astype(np.float32)
        self._conf = rows.score[order].astype(np.float32)
        self._cls = rows.cls[order]

    def detect_frames(self, frames: list[Frame]) -> list[Detections]:
        """Detections of each frame (by its 0-based source index)."""
        out = []
        for frame in frames:
            lo, hi = np.searchsorted(self._frame, [frame.index + 1, frame.index + 2])
            out.append(Detections(self._xyxy[lo:hi], self._conf[lo:hi], self._cls[lo:hi]))
        return out
