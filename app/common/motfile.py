"""MOTChallenge text files at the edges: ``frame,id,x,y,w,h,score,class,-1,-1``, frames 1-based.

Detections files have id ``-1``; tracks and ground truth have ids. The class id sits in the 8th column as in
MOT17 ground truth (``-1`` when unknown). A malformed line is an :class:`InputFormatError` naming the file
and the line, never silently dropped.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.common.text_lines import text_lines
from app.errors import InputFormatError
from app.values import TrackPoints


@dataclass(frozen=True)
class MotRows:
    """Rows of one MOTChallenge file.

    frame: (N,) int64, 1-based. ids: (N,) int64 (-1 for detections). xywh: (N, 4) float64 top-left x, y,
    width, height in pixels. score: (N,) float64 (the 7th column: confidence, or the gt 'consider' flag).
    cls: (N,) int64 class id from the 8th column (-1 unknown). visibility: (N,) float64 the 9th column.
    """

    frame: np.ndarray
    ids: np.ndarray
    xywh: np.ndarray
    score: np.ndarray
    cls: np.ndarray
    visibility: np.ndarray

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def xyxy(self) -> np.ndarray:
        return np.concatenate([self.xywh[:, :2], self.xywh[:, :2] + self.xywh[:, 2:]], axis=1)

    def select(self, mask: np.ndarray) -> MotRows:
        return MotRows(
            self.frame[mask], self.ids[mask], self.xywh[mask], self.score[mask], self.cls[mask], self.visibility[mask]
        )


def read_mot(path: Path) -> MotRows:
    """Parse a MOTChallenge file (comma or whitespace separated, 6 to 10 columns)."""
    parts = list(iter_mot(path))
    return _concatenate(parts) if parts else _rows(np.zeros((0, 10)))


def iter_mot(path: Path, chunk_lines: int = 100_000) -> Iterator[MotRows]:
    """The rows of a MOTChallenge file in file order, ``chunk_lines`` lines at a time (as :func:`read_mot`
    parses them, without holding the whole file)."""
    path = Path(path)
    rows: list[list[float]] = []
    for lineno, line in text_lines(path, comment="#"):
        rows.append(_parse_line(path, lineno, line))
        if len(rows) == chunk_lines:
            yield _rows(np.asarray(rows, np.float64))
            rows = []
    if rows:
        yield _rows(np.asarray(rows, np.float64))


def frames_ascending(path: Path) -> bool:
    """Whether the frame numbers of a MOTChallenge file never decrease from one row to the next (a cheap scan of
    the first column; the rows are not checked here)."""
    last = -1.0
    try:
        with Path(path).open() as source:
            for line in source:
                line = line.lstrip()
                if not line or line.startswith("#"):
                    continue
                head = line.split(",", 1)[0].split(None, 1)[0]
                try:
                    frame = float(head)
                except ValueError:
                    return False
                if frame < last:
                    return False
                last = frame
    except (OSError, UnicodeDecodeError):
        return False
    return True


def _parse_line(path: Path, lineno: int, line: str) -> list[float]:
    """The 10 values of one line (missing columns -1)."""
    fields = line.replace(",", " ").split()
    if len(fields) < 6:
        raise InputFormatError(f"{path}:{lineno}: expected at least 6 columns, got {len(fields)}")
    try:
        values = [float(v) for v in fields[:10]]
    except ValueError as exc:
        raise InputFormatError(f"{path}:{lineno}: not a number: {exc}") from exc
    values += [-1.0] * (10 - len(values))
    if not all(math.isfinite(v) for v in values):
        raise InputFormatError(f"{path}:{lineno}: not a finite number: {', '.join(fields[:10])}")
    if values[0] < 1 or values[0] != int(values[0]):
        raise InputFormatError(f"{path}:{lineno}: frame must be an integer >= 1, got {fields[0]}")
    if values[4] < 0 or values[5] < 0:
        raise InputFormatError(f"{path}:{lineno}: negative box width or height")
    return values


def _rows(data: np.ndarray) -> MotRows:
    data = data.reshape(-1, 10)
    return MotRows(
        frame=data[:, 0].astype(np.int64),
        ids=data[:, 1].astype(np.int64),
        xywh=data[:, 2:6].copy(),
        score=data[:, 6].copy(),
        cls=data[:, 7].astype(np.int64),
        visibility=data[:, 8].copy(),
    )


def _concatenate(parts: list[MotRows]) -> MotRows:
    if len(parts) == 1:
        return parts[0]
    return MotRows(
        *(
            np.concatenate([getattr(p, f) for p in parts])
            for f in ("frame", "ids", "xywh", "score", "cls", "visibility")
        )
    )


def write_mot(
    path: Path, frame: np.ndarray, ids: np.ndarray, xyxy: np.ndarray, score: np.ndarray, cls: np.ndarray
) -> None:
    """Write rows as ``frame,id,x,y,w,h,score,class,-1,-1`` sorted by frame then id (frames 1-based)."""
    frame = np.asarray(frame, np.int64)
    ids = np.asarray(ids, np.int64)
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    score = np.asarray(score, np.float64)
    cls = np.asarray(cls, np.int64)
    order = np.lexsort((ids, frame))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as out:
        for i in order:
            x1, y1, x2, y2 = xyxy[i]
            out.write(
                f"{frame[i]},{ids[i]},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},{score[i]:.4f},{cls[i]},-1,-1\n"
            )


def rows_from_points(points: TrackPoints) -> MotRows:
    """Stored track points (0-based frames) as MOTChallenge rows (1-based frames), e.g. to score them."""
    xyxy = points.xyxy.astype(np.float64)
    return MotRows(
        frame=points.frame + 1,
        ids=points.track_id.copy(),
        xywh=np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1),
        score=points.conf.astype(np.float64),
        cls=points.cls.copy(),
        visibility=np.full(len(points), -1.0),
    )
