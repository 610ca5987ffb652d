"""Tiny inputs for the ReID tests: coloured-rectangle identities, a small video with MOT ground truth."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.reid.dataset import CropSet


def rectangle_identities(n_ids: int, per_id: int, seed: int, hw: tuple[int, int] = (32, 64)) -> CropSet:
    """Crops of ``n_ids`` two-tone 'vehicles' (top and bottom colour per identity) on a grey noisy background,
    each crop with its own jitter of extent, gain and noise. frame = running index, source 0."""
    rng = np.random.default_rng(seed)
    colours = rng.integers(30, 226, (n_ids, 2, 3))
    crops, ids = [], []
    for i in range(n_ids):
        for _ in range(per_id):
            image = rng.integers(0, 60, (*hw, 3)).astype(np.float32) + 80
            y0, x0 = rng.integers(0, 5, 2)
            y1, x1 = hw[0] - rng.integers(0, 5), hw[1] - rng.integers(0, 8)
            mid = (y0 + y1) // 2
            gain = rng.uniform(0.8, 1.2)
            image[y0:mid, x0:x1] = colours[i, 0] * gain
            image[mid:y1, x0:x1] = colours[i, 1] * gain
            image += rng.normal(0, 8, image.shape)
            crops.append(np.clip(image, 0, 255).astype(np.uint8))
            ids.append(i)
    n = len(ids)
    return CropSet(np.stack(crops), np.asarray(ids, np.int64), np.zeros(n, np.int64), np.arange(n, dtype=np.int64))


COLOURS = {1: (0, 0, 255), 2: (0, 255, 0), 3: (255, 0, 0)}  # BGR per gt id


def write_mot_clip(folder: Path, n_frames: int = 6, size: tuple[int, int] = (160, 120)) -> tuple[Path, Path]:
    """An MJPG clip of three solid rectangles moving right, with ``gt.txt`` rows ``frame,id,x,y,w,h,1,cls,vis,-1``.

    id 1 has visibility 0.3 (below the default 0.6 filter); id 3 is class 2 (truck, the others 0) and touches
    the left border in frame 1.
    Returns (video, gt).
    """
    width, height = size
    video = folder / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, size)
    lines = []
    for f in range(n_frames):
        image = np.full((height, width, 3), 128, np.uint8)
        for tid, (x, y, vis) in {1: (10 + 5 * f, 10, 0.3), 2: (20 + 5 * f, 50, 1.0), 3: (5 * f, 85, 1.0)}.items():
            cv2.rectangle(image, (x, y), (x + 39, y + 19), COLOURS[tid], -1)
            lines.append(f"{f + 1},{tid},{x},{y},40,20,1,{2 if tid == 3 else 0},{vis},-1")
        writer.write(image)
    writer.release()
    gt = folder / "gt.txt"
    gt.write_text("\n".join(lines) + "\n")
    return video, gt
