"""Crops of stored tracks: which points to cut, reading just those frames, and aspect-keeping letterboxes.

The type classifier sees each crop letterboxed (the box scaled to fit a square, padded with grey) rather than
stretched to a fixed size as the ReID crops are: the height-to-length ratio of a box is what tells a tall panel
van from a car, and a stretch to 64 x 128 throws it away.

Example::

    rows = pick_points(boxes.xyxy, boxes.conf, 8, (info.width, info.height))
    images = dict(frames_at(video, boxes.frame[rows]))            # frame index -> (H, W, 3) uint8 BGR
    crops = np.stack([letterbox(images[f], b, 64) for f, b in zip(boxes.frame[rows], boxes.xyxy[rows])])
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from app.errors import VideoError
from app.video.reader import probe

PAD_GREY = 114
"""Letterbox padding, the grey the detector's letterbox uses too."""

SEEK_GAP = 120
"""Frames ahead beyond which :func:`frames_at` seeks instead of grabbing its way forward (a grab costs a demux
and a partial decode; a seek costs a decode from the previous key frame)."""


def resolve_video(stored_path: str, size_bytes: int | None, videos_dir: Path | None) -> Path | None:
    """The file of a stored video: ``videos_dir/<its file name>`` when ``videos_dir`` is given (the videos were
    moved), else the stored path; None when that file is missing or its size differs from the stored size.

    The name comes from the database, never from a request, so a web page cannot steer it to another file.
    """
    path = Path(videos_dir) / Path(stored_path).name if videos_dir is not None else Path(stored_path)
    if not path.is_file():
        return None
    if size_bytes is not None and path.stat().st_size != size_bytes:
        return None
    return path


def frames_at(path: Path, frames: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """Decode only the given 0-based frames of a video, in increasing order, one at a time.

    frames: (M,) int indices in any order, repeats allowed. Yields ``(index, image)`` with image (H, W, 3) uint8
    BGR; frames beyond the end of the video are not yielded. VideoError for a file that is not a usable video.
    """
    wanted = np.unique(np.asarray(frames, np.int64))
    wanted = wanted[wanted >= 0]
    probe(path)
    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not capture.isOpened():
        raise VideoError(f"{path}: cannot open the video")
    try:
        position = 0  # index of the frame the next grab returns
        for index in wanted.tolist():
            if index - position > SEEK_GAP:
                capture.set(cv2.CAP_PROP_POS_FRAMES, index)
                position = int(capture.get(cv2.CAP_PROP_POS_FRAMES))
            while position < index and capture.grab():
                position += 1
            if position != index:
                return
            ok, image = capture.read()
            if not ok:
                return
            position += 1
            yield index, image
    finally:
        capture.release()


def pick_points(xyxy: np.ndarray, conf: np.ndarray, k: int, frame_size: tuple[int, int]) -> np.ndarray:
    """Indices of up to ``k`` points of one track to cut crops at, evenly spread along it.

    xyxy: (M, 4) boxes in source pixels, in frame order; conf: (M,); frame_size: (width, height). Boxes touching
    the frame border (a vehicle partly out of the picture) and the least confident third are avoided while
    enough other points remain. Returns (min(k, M),) int64 indices in increasing order.
    """
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    m = len(xyxy)
    if m == 0 or k <= 0:
        return np.zeros(0, np.int64)
    width, height = frame_size
    inside = (xyxy[:, 0] > 1) & (xyxy[:, 1] > 1) & (xyxy[:, 2] < width - 1) & (xyxy[:, 3] < height - 1)
    confident = np.asarray(conf, np.float64) >= np.quantile(conf, 1 / 3)
    candidates = np.arange(m)
    for keep in (inside & confident, inside):
        if keep.sum() >= min(k, m):
            candidates = np.flatnonzero(keep)
            break
    n = min(k, len(candidates))
    return candidates[np.linspace(0, len(candidates) - 1, n).round().astype(np.int64)]


def letterbox(image: np.ndarray, box: np.ndarray, size: int, margin: float = 0.0) -> np.ndarray:
    """A box of ``image`` scaled to fit a ``size`` x ``size`` square, aspect kept, padded with :data:`PAD_GREY`.

    image: (H, W, 3) uint8; box: (4,) x1, y1, x2, y2 source pixels, widened by ``margin`` times its size on each
    side and clipped to the image. Returns (size, size, 3) uint8.
    """
    x1, y1, x2, y2 = (float(v) for v in box)
    dx, dy = margin * (x2 - x1), margin * (y2 - y1)
    h_img, w_img = image.shape[:2]
    left, top = int(np.clip(np.floor(x1 - dx), 0, w_img - 1)), int(np.clip(np.floor(y1 - dy), 0, h_img - 1))
    right, bottom = int(np.clip(np.ceil(x2 + dx), left + 1, w_img)), int(np.clip(np.ceil(y2 + dy), top + 1, h_img))
    patch = image[top:bottom, left:right]
    scale = size / max(patch.shape[0], patch.shape[1])
    w = max(1, min(size, int(round(patch.shape[1] * scale))))
    h = max(1, min(size, int(round(patch.shape[0] * scale))))
    out = np.full((size, size, 3), PAD_GREY, np.uint8)
    y0, x0 = (size - h) // 2, (size - w) // 2
    out[y0 : y0 + h, x0 : x0 + w] = cv2.resize(patch, (w, h), interpolation=cv2.INTER_AREA)
    return out


def track_crops(
    path: Path, frame: np.ndarray, xyxy: np.ndarray, size: int, margin: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Letterboxed crops of boxes of one video, decoding each needed frame once.

    frame: (M,) 0-based frames; xyxy: (M, 4) source pixels. Returns (crops (M', size, size, 3) uint8, rows (M',)
    int64 indices into the inputs) for the rows whose frame the video has, in input order.
    """
    frame = np.asarray(frame, np.int64)
    xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
    crops: dict[int, np.ndarray] = {}
    for index, image in frames_at(path, frame):
        for row in np.flatnonzero(frame == index).tolist():
            crops[row] = letterbox(image, xyxy[row], size, margin)
    rows = np.array(sorted(crops), np.int64)
    if not len(rows):
        return np.zeros((0, size, size, 3), np.uint8), rows
    return np.stack([crops[r] for r in rows.tolist()]), rows
