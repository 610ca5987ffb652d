"""A YOLO-txt dataset cut from rendered synthetic clips (:func:`app.video.synthetic.render_scene`).

Every ``frame_step``-th frame of each clip becomes an image, its gt.txt rows the labels. Boxes that a detector
cannot be asked to find are left out of the labels, in every split alike (train, val and test), so training and
scoring agree on what counts as a vehicle:

- heavily occluded vehicles, visibility < ``min_visibility`` (0.3): mostly hidden behind a nearer vehicle;
- slivers at the frame edge, a clipped box narrower or lower than ``min_box_px`` (8 px): a vehicle entering
  or leaving the picture.

A detection on such a vehicle therefore counts as a false positive when the dataset is scored; that costs a
little precision and keeps the rule simple (YOLO txt has no way to mark a box "ignore").

Clips use different seeds per split (train: ``seed, seed + 1, ...``; then val; then test), so val and test
frames are of traffic the model never saw. Class mix and traffic density are varied per clip.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np

from app import CLASS_NAMES
from app.common.motfile import read_mot
from app.train.datasets import DATA_YAML, write_data_yaml, write_yolo_labels
from app.video.reader import read_frames
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

BALANCED_MIX = (0.4, 0.2, 0.2, 0.2)
"""Class mix of the clips (car, bus, truck, van): more buses than real traffic, so every class gets examples."""


def synthetic_dataset(
    out_dir: Path,
    n_clips: int = 4,
    seed: int = 0,
    val_clips: int = 1,
    test_clips: int = 0,
    duration_s: float = 20.0,
    frame_step: int = 5,
    size: tuple[int, int] = (640, 360),
    min_visibility: float = 0.3,
    min_box_px: float = 8.0,
    class_mix: tuple[float, float, float, float] = BALANCED_MIX,
) -> Path:
    """Render ``n_clips`` training clips (+ ``val_clips``, ``test_clips``) and write a dataset; returns DATA.yaml.

    size: (width, height) of the frames; duration_s and frame_step set how many frames each clip gives
    (``duration_s * 10 / frame_step`` at the generator's 10 fps).
    """
    out_dir = Path(out_dir)
    plan = [("train", n_clips), ("val", val_clips), ("test", test_clips)]
    clip_seed = seed
    with tempfile.TemporaryDirectory() as tmp:
        for split, count in plan:
            for _ in range(count):
                rng = np.random.default_rng(clip_seed)
                spec = SceneSpec(
                    width=size[0],
                    height=size[1],
                    duration_s=duration_s,
                    seed=clip_seed,
                    arrivals_per_min=float(rng.uniform(40.0, 90.0)),
                    class_mix=class_mix,
                )
                files = render_scene(spec, Path(tmp) / f"clip{clip_seed}")
                _write_frames(
                    files.video, files.gt, out_dir, split, f"s{clip_seed:04d}", frame_step, min_visibility, min_box_px
                )
                clip_seed += 1
    splits = {split: f"images/{split}" for split, count in plan if count}
    return write_data_yaml(out_dir / DATA_YAML, CLASS_NAMES, splits)


def _write_frames(
    video: Path,
    gt: Path,
    out_dir: Path,
    split: str,
    prefix: str,
    frame_step: int,
    min_visibility: float,
    min_box_px: float,
) -> None:
    rows = read_mot(gt)
    xyxy = rows.xyxy
    keep = (rows.visibility >= min_visibility) & (rows.xywh[:, 2] >= min_box_px) & (rows.xywh[:, 3] >= min_box_px)
    for frame in read_frames(video):
        if frame.index % frame_step:
            continue
        name = f"{prefix}_f{frame.index:05d}"
        image_path = out_dir / "images" / split / f"{name}.png"
        image_path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(image_path), frame.image)
        mine = keep & (rows.frame == frame.index + 1)
        h, w = frame.image.shape[:2]
        write_yolo_labels(out_dir / "labels" / split / f"{name}.txt", xyxy[mine], rows.cls[mine], w, h)
