"""``traffic-job detect``: a video file, a folder of images, or a folder of videos -> MOTChallenge det files.

Each video or image sequence gets ``<out_dir>/<name>.det.txt`` with rows ``frame,-1,x,y,w,h,score,class,-1,-1``
(frames 1-based: the source frame index + 1 for videos, the position in natural name order for image folders,
so ``frame_2.jpg`` comes before ``frame_10.jpg``). In a folder of videos each video is detected alone: one that
cannot be read fails by itself, and the others are still written.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.common.motfile import write_mot
from app.detect.detector import Detector
from app.errors import ConfigError, VideoError
from app.values import Detections
from app.video.reader import read_frames

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".mpg", ".mpeg", ".webm")


@dataclass(frozen=True)
class Detected:
    """One video or image folder of a ``detect`` run: the det file written, or why it failed."""

    source: Path
    det_file: Path | None
    error: str | None = None


def detect_source(
    source: Path,
    detector: Detector,
    out_dir: Path,
    sample_fps: float | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> list[Detected]:
    """Run the detector over ``source`` and write one det file per video or image folder.

    ``log`` gets a note when ``sample_fps`` cannot apply: an image folder has no frame rate, so every image is
    detected.

    A single video or an image folder that cannot be read raises VideoError; in a folder of videos each video that
    cannot be read is returned with its error and the others are still detected. ConfigError, before anything is
    detected, for an ``out_dir`` that is a file, a folder holding both images and videos, or two videos of one
    name (``a.avi`` and ``a.mp4`` would write one ``a.det.txt``).
    """
    source = Path(source)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out: {out_dir} is a file, expected the folder for the det files")
    if source.is_file():
        return [
            Detected(source, _write(out_dir / f"{source.stem}.det.txt", detector, _video_frames(source, sample_fps)))
        ]
    if not source.is_dir():
        raise ConfigError(f"{source}: no such video file or folder")
    entries = sorted((p for p in source.iterdir() if p.is_file()), key=natural_order)
    images = [p for p in entries if p.suffix.lower() in IMAGE_SUFFIXES]
    videos = [p for p in entries if p.suffix.lower() in VIDEO_SUFFIXES]
    if images and videos:
        raise ConfigError(
            f"{source}: holds both images ({images[0].name}, ...) and videos ({videos[0].name}, ...): a folder is one "
            "image sequence or a set of videos"
        )
    if images:
        if sample_fps is not None:
            log(
                f"note: an image folder has no frame rate: --sample-fps {sample_fps:g} does not apply, every image "
                "is detected"
            )
        return [Detected(source, _write(out_dir / f"{source.name}.det.txt", detector, _image_frames(images)))]
    if not videos:
        raise ConfigError(f"{source}: folder holds no images ({', '.join(IMAGE_SUFFIXES)}) and no videos")
    named: dict[str, Path] = {}
    for video in videos:
        if video.stem in named:
            raise ConfigError(
                f"{source}: {named[video.stem].name} and {video.name} would both write {video.stem}.det.txt: "
                "rename one, or detect them into two --out folders"
            )
        named[video.stem] = video
    done = []
    for video in videos:
        try:
            done.append(
                Detected(video, _write(out_dir / f"{video.stem}.det.txt", detector, _video_frames(video, sample_fps)))
            )
        except VideoError as exc:
            done.append(Detected(video, None, str(exc)))
    return done


def natural_order(path: Path) -> tuple[tuple[tuple[int, int | str], ...], str]:
    """Sort key of a file name with its runs of digits compared as numbers: ``2.jpg`` before ``10.jpg``; names
    equal that way (``2.jpg``, ``02.jpg``; ``A.jpg``, ``a.jpg``) in the order of the name itself, so the frame
    numbers never depend on the order the file system lists them in."""
    parts = re.split(r"(\d+)", path.name.lower())
    return tuple((1, int(part)) if i % 2 else (0, part) for i, part in enumerate(parts)), path.name


def _video_frames(path: Path, sample_fps: float | None) -> Iterator[tuple[int, np.ndarray]]:
    for frame in read_frames(path, sample_fps, prefetch=8):
        yield frame.index + 1, frame.image


def _image_frames(paths: list[Path]) -> Iterator[tuple[int, np.ndarray]]:
    size = None
    for number, path in enumerate(paths, start=1):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise VideoError(f"{path}: not a readable image")
        if size is None:
            size = image.shape[:2]
        elif image.shape[:2] != size:
            raise VideoError(
                f"{path}: {image.shape[1]}x{image.shape[0]} where {paths[0].name} is {size[1]}x{size[0]}: the images "
                "of one sequence must have one size"
            )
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
