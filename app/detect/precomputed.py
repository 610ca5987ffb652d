"""Detections read from MOTChallenge det files instead of running a detector (``process --detections``).

The file for a video is found in the detections folder by the video's stem, matched literally (a name like
``x [2]`` is no pattern): ``<stem>.txt``, ``<stem>.det.txt`` or ``<stem>.<tag>.det.txt`` (as the reference files
``video.yolov5n.det.txt`` are named). A ``<stem>.<tag>.det.txt`` whose ``<stem>.<tag>`` is the stem of another
video beside this one is that video's file, never this one's. None found, or more than one, fails the video.
"""

from __future__ import annotations

import bisect
import functools
import os
from pathlib import Path

import numpy as np

from app import CLASS_NAMES, EXTRA_CLASS_NAMES, STORED_CLASS_NAMES
from app.common.files import file_sha256
from app.common.motfile import MotRows, frames_ascending, iter_mot, read_mot
from app.errors import InputFormatError
from app.values import Detections, Frame


@functools.lru_cache(maxsize=8)
def _listing(folder: str, mtime_ns: int) -> tuple[str, ...]:
    """Sorted names in ``folder``; keyed by its mtime, so a run over thousands of videos lists it once."""
    return tuple(sorted(os.listdir(folder)))


def _names_starting(folder: Path, prefix: str) -> list[str]:
    names = _listing(str(folder), folder.stat().st_mtime_ns)
    start = bisect.bisect_left(names, prefix)
    end = start
    while end < len(names) and names[end].startswith(prefix):
        end += 1
    return list(names[start:end])


def find_detection_file(folder: Path, video: Path) -> Path:
    """The det file of ``video`` in ``folder`` (or ``folder`` itself when it is a file).

    Raises :class:`InputFormatError` when there is none, or when several could be it (the message lists them).
    """
    if folder.is_file():
        return folder
    stem = video.stem
    try:
        tagged = [
            n
            for n in _names_starting(folder, f"{stem}.")
            if n.endswith(".det.txt") and len(n) > len(stem) + len("..det.txt") and (folder / n).is_file()
        ]
        # x.v2.det.txt belongs to a video x.v2.avi beside x.avi
        others = (
            {Path(n).stem for n in _names_starting(video.parent, f"{stem}.") if n != video.name} if tagged else set()
        )
    except OSError as exc:
        raise InputFormatError(f"{video}: cannot list {folder}: {exc.strerror or exc}") from exc
    mine = [n for n in (f"{stem}.txt", f"{stem}.det.txt") if (folder / n).is_file()]
    mine += [n for n in tagged if n not in mine and n[: -len(".det.txt")] not in others]
    if len(mine) > 1:
        raise InputFormatError(
            f"{video}: more than one detections file could be its own in {folder}: {', '.join(mine)}"
        )
    if not mine:
        raise InputFormatError(f"{video}: no detections file {stem}.txt or {stem}[.*].det.txt in {folder}")
    return folder / mine[0]


OUTSIDE_MARGIN = 0.05
"""How far outside the frame (a share of its width and height) a box may lie: simulated detections, as the demo's,
jitter a box at the edge a pixel or two past it; a det file of another frame size puts boxes far outside."""


class PrecomputedDetections:
    """Detections of one video from its det file, served per frame (frames in the file are 1-based).

    A file whose frames never go back (as detectors write them, and the reference files are) is read as the
    video goes, a chunk of lines at a time, so memory does not grow with the video; any other file is read and
    sorted whole first. The 8th column is the class id of :data:`app.STORED_CLASS_NAMES` (0 car, 1 bus, 2 truck,
    3 van, 4 motorcycle, 5 bicycle; -1 unknown): an id outside them (a COCO truck, 7) is an
    :class:`InputFormatError`, since another numbering would count every vehicle in a wrong class. Of the
    two-wheelers only those named in ``extra_classes`` are served, as the detector keeps them only when
    ``detector.extra_classes`` names them (``track`` keeps both). Once :attr:`frame_size` is set (``process``
    sets the video's), a box lying wholly outside that frame, by more than :data:`OUTSIDE_MARGIN` of its size, is
    an :class:`InputFormatError` too: no detector gives one, so the file is another video's, or was made at
    another size.
    """

    CHUNK_LINES = 10_000
    """Lines read at a time from a file in frame order."""

    def __init__(self, path: Path, extra_classes: tuple[str, ...] = EXTRA_CLASS_NAMES) -> None:
        self.path = path
        self._kept = [i for i, name in enumerate(STORED_CLASS_NAMES) if name in CLASS_NAMES or name in extra_classes]
        self.model_sha256 = file_sha256(path)
        if frames_ascending(path):
            self._chunks = iter_mot(path, self.CHUNK_LINES)
        else:
            self._chunks = iter([_sorted(read_mot(path))])
        self._frame = np.zeros(0, np.int64)
        self._xyxy = np.zeros((0, 4), np.float32)
        self._conf = np.zeros(0, np.float32)
        self._cls = np.zeros(0, np.int64)
        self._exhausted = False
        self.frame_size: tuple[int, int] | None = None
        """(width, height) of the video's frames, when known: boxes must overlap it."""

    def detect_frames(self, frames: list[Frame]) -> list[Detections]:
        """Detections of each frame (by its 0-based source index), frames asked for in ascending order."""
        return [self.frame_detections(frame.index) for frame in frames]

    def frame_detections(self, index: int) -> Detections:
        """Detections of the frame with 0-based source index ``index``; indices asked for in ascending order (the
        rows of the frames before it are forgotten)."""
        wanted = index + 1
        while not self._exhausted and (len(self._frame) == 0 or self._frame[-1] <= wanted):
            self._read_chunk()
        lo, hi = np.searchsorted(self._frame, [wanted, wanted + 1])
        detections = Detections(self._xyxy[lo:hi], self._conf[lo:hi], self._cls[lo:hi])
        self._drop(hi)
        return detections

    @property
    def held_rows(self) -> int:
        """Rows of the file read and not yet served."""
        return len(self._frame)

    def rows_left(self) -> bool:
        """Whether rows of the file are left to serve (reading the next chunk when none is held)."""
        if not len(self._frame) and not self._exhausted:
            self._read_chunk()
        return bool(len(self._frame))

    def last_frame_after(self, index: int) -> int | None:
        """The last (1-based) frame of the file's rows past the frame with 0-based index ``index``, None when there
        are none; reads the rest of the file, a chunk at a time."""
        last = None
        while self.rows_left():
            after = self._frame[self._frame > index + 1]
            if len(after):
                last = int(after.max()) if last is None else max(last, int(after.max()))
            self._drop(len(self._frame))
        return last

    def _read_chunk(self) -> None:
        rows = next(self._chunks, None)
        if rows is None:
            self._exhausted = True
            return
        alien = (rows.cls < -1) | (rows.cls >= len(STORED_CLASS_NAMES))
        if alien.any():
            at = int(np.argmax(alien))
            raise InputFormatError(
                f"{self.path}: frame {rows.frame[at]}: class id {rows.cls[at]} is none of traffic-job's "
                f"({', '.join(f'{i} {name}' for i, name in enumerate(STORED_CLASS_NAMES))}, -1 unknown); a det file "
                "numbered otherwise (COCO: 2 car, 5 bus, 7 truck) needs its ids mapped to these"
            )
        if self.frame_size is not None:
            self._check_inside(rows)
        if len(self._kept) < len(STORED_CLASS_NAMES):
            rows = rows.select(np.isin(rows.cls, [-1, *self._kept]))
        self._frame = np.concatenate([self._frame, rows.frame])
        self._xyxy = np.concatenate([self._xyxy, rows.xyxy.astype(np.float32)])
        self._conf = np.concatenate([self._conf, rows.score.astype(np.float32)])
        self._cls = np.concatenate([self._cls, rows.cls])

    def _check_inside(self, rows: MotRows) -> None:
        """InputFormatError naming the first of ``rows`` whose box lies wholly outside :attr:`frame_size`."""
        assert self.frame_size is not None
        width, height = self.frame_size
        dx, dy = OUTSIDE_MARGIN * width, OUTSIDE_MARGIN * height
        x1, y1, x2, y2 = rows.xyxy.T
        outside = (x1 >= width + dx) | (y1 >= height + dy) | (x2 <= -dx) | (y2 <= -dy)
        if outside.any():
            at = int(np.argmax(outside))
            x, y, w, h = (float(v) for v in rows.xywh[at])
            raise InputFormatError(
                f"{self.path}: frame {rows.frame[at]}: the box x {x:g}, y {y:g}, w {w:g}, h {h:g} lies outside the "
                f"video's {width}x{height} frame (as do {int(outside.sum())} of the {len(rows)} boxes read with it): "
                "it is another video's det file, or one made at another frame size"
            )

    def _drop(self, k: int) -> None:
        """Forget the first ``k`` rows (frames already served)."""
        if k:
            self._frame, self._xyxy = self._frame[k:], self._xyxy[k:]
            self._conf, self._cls = self._conf[k:], self._cls[k:]


def _sorted(rows: MotRows) -> MotRows:
    return rows.select(np.argsort(rows.frame, kind="stable"))
