"""``traffic-job detect``: a video file, a folder of images, or a folder of videos -> MOTChallenge det files.

Each video or image sequence gets ``<out_dir>/<name>.det.txt`` with rows ``frame,-1,x,y,w,h,score,class,-1,-1``
(frames 1-based: the source frame index + 1 for videos, the position in name order for image folders).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from app.common.motfile import write_mot
from app.detect.detector import Detector
from app.errors import VideoError
from app.values import Detections
from app.video.reader import read_frames

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".mpg", ".mpeg", ".webm")


def detect_source(source: Path, detector: Detector, out_dir: Path, sample_fps: float | None = None) -> list[Path]:
    """Run the detector over ``source`` and write one det file per video or image folder; returns their paths."""
    source = Path(source)
    if source.is_file():
        return [_write(out_dir / f"{source.stem}.det.txt", detector, _video_frames(source, sample_fps))]
    if not source.is_dir():
        raise VideoError(f"{source}: no such video file or folder")
    entries = sorted(p for p in source.iterdir() if p.is_file())
    images = [p for p in entries if p.suffix.lower() in IMAGE_SUFFIXES]
    if images:
        return [_write(out_dir / f"{source.name}.det.txt", detector, _image_frames(images))]
    videos = [p for p in entries if p.suffix.lower() in VIDEO_SUFFIXES]
    if not videos:
        raise VideoError(f"{source}: folder holds no images ({', '.join(IMAGE_SUFFIXES)}) and no videos")
    return [_write(out_dir / f"{v.stem}.det.txt", detector, _video_frames(v, sample_fps)) for v in videos]


def _video_frames(path: Path, sample_fps: float | None) -> Iterator[tuple[int, np.ndarray]]:
    for frame in read_frames(path, sample_fps, prefetch=8):
        yield frame.index + 1, frame.image


def _image_frames(paths: list[Path]) -> Iterator[tuple[int, np.ndarray]]:
    for number, path in enumerate(paths, start=1):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise VideoError(f"{path}: not a readable image")
        yield number, image


def _write(path: Path, detector: Detector, frames: Iterable[tuple[int, np.ndarray]]) -> Path:
    numbers: list[np.ndarray] = []
    found: list[Detections] = []
    batch: list[tuple[int, np.ndarray]] = []

    def flush() -> None:
        for (number, _), dets in zip(batch, detector.detect([image for _, image in batch])):
            numbers.append(np.full(len(dets), number, np.int64))
            found.append(dets)
        batch.clear()

    for item in frames:
        batch.append(item)
        if len(batch) >= max(1, detector.config.batch_size):
            flush()
    flush()
    frame = np.concatenate(numbers) if numbers else np.zeros(0, np.int64)
    xyxy = np.concatenate([d.xyxy for d in found]) if found else np.zeros((0, 4), np.float32)
    conf = np.concatenate([d.conf for d in found]) if found else np.zeros(0, np.float32)
    cls = np.concatenate([d.cls for d in found]) if found else np.zeros(0, np.int64)
    write_mot(path, frame, np.full(len(frame), -1), xyxy, conf, cls)
    return path
