"""Backdrops for pictures of a camera: a frame grabbed from one of its videos, or a blank canvas of its size."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.errors import VideoError
from app.report.drawing import blank_canvas
from app.video.reader import read_frames


def grab_frame(video_path: str | Path, index: int = 0) -> np.ndarray | None:
    """Frame ``index`` (0-based) of a video as an (H, W, 3) uint8 BGR image; None when the file cannot give it."""
    try:
        frames = read_frames(video_path, keep_partial=True)
        for frame in frames:
            if frame.index >= index:
                frames.close()
                return frame.image
    except VideoError:
        return None
    return None


def camera_backdrop(video_paths: list[str], size: tuple[int, int] | None) -> tuple[np.ndarray, str]:
    """The first frame of the first readable video in ``video_paths``, else a blank canvas of ``size`` (w, h).

    Returns the image and where it came from (the video path, or ``"blank"``). Without a size the canvas is
    1280 x 720.
    """
    for path in video_paths:
        if Path(path).is_file():
            image = grab_frame(path)
            if image is not None:
                return image, path
    width, height = size if size and size[0] and size[1] else (1280, 720)
    return blank_canvas(width, height), "blank"
