"""Synthetic road clips with exact ground truth, for tests, the demo, and detector and ReID training.

``render_scene`` simulates traffic on the road of :mod:`app.video.scene`, draws it frame by frame and writes
into ``out_dir``:

- ``<camera>_<YYYYmmddTHHMMSS>.avi``: MJPG video; the name matches ``InputConfig.camera_pattern``, so camera
  id and start time come from it;
- ``gt.txt``: MOTChallenge ground truth ``frame,id,x,y,w,h,1,class,visibility,-1`` (frames 1-based; class car
  0, bus 1, truck 2, van 3; boxes clipped to the frame; visibility = share of the vehicle's pixels in the
  frame not hidden by nearer vehicles, 1.0 when unoccluded), one row per frame a vehicle is at least partly in;
- ``zones.yaml``: the camera file (SPEC section 6) with count lines, the bus-stop dwell zone and the
  origin/destination zones;
- ``truth.json``: counts, crossings (with their speed), zone visits and dwell, movements, the O-D matrix and
  each track's mean speed, computed from the generator's trajectories and the scene's ground plane
  (:func:`app.video.scene.ground_from_image`) by :mod:`app.video.scene_truth` (conventions inside the file).

Example::

    files = render_scene(SceneSpec(duration_s=20, seed=3), tmp_path)
    noisy_detections(files.gt, tmp_path / "det.txt", drop=0.1, jitter_px=2.0)
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np
import yaml

from app import CLASS_NAMES
from app.common.motfile import read_mot, write_mot
from app.errors import VideoError
from app.video.background import road_background
from app.video.scene import REF_H, RoadPath, SceneSpec, depth_scale, ground_from_image, zones_config
from app.video.scene_truth import __doc__ as TRUTH_CONVENTIONS
from app.video.scene_truth import nudge_off_boundaries, scene_truth
from app.video.sprites import VehicleSprites, vehicle_sprites
from app.video.traffic import Motion, Vehicle, simulate

DEFAULT_START = datetime(2024, 1, 1, 8, 0, 0)
NOISE_PATTERNS = 8
"""Sensor noise is drawn once as this many frames of Gaussian noise and cycled: drawing it fresh for every
frame would cost more than the rest of the rendering."""
SHADOW = (46, 47, 49)


@dataclass(frozen=True)
class SceneFiles:
    """What :func:`render_scene` wrote: the folder, video, ground truth, camera file and truth."""

    out_dir: Path
    video: Path
    gt: Path
    zones: Path
    truth: Path


@dataclass(frozen=True)
class _Boxes:
    """Rows of :class:`Motion` that show in the clip: unclipped boxes (M, 4) px and MOT ids (M,), 1-based."""

    motion_rows: np.ndarray
    xyxy: np.ndarray
    track_id: np.ndarray


def _boxes(spec: SceneSpec, vehicles: list[Vehicle], motion: Motion, zones: dict) -> _Boxes:
    """Box of every row: apparent length foreshortens with heading, size follows the depth scale."""
    v = motion.vehicle
    length = np.array([x.length for x in vehicles])[v]
    height = np.array([x.height for x in vehicles])[v]
    end_width = np.array([x.end_width for x in vehicles])[v]
    scale = depth_scale(motion.anchor[:, 1] / (spec.height / REF_H))
    w = scale * (length * np.abs(np.cos(motion.heading)) + end_width * np.abs(np.sin(motion.heading)))
    h = scale * height
    ax, ay = motion.anchor[:, 0], motion.anchor[:, 1]
    # 2 decimals, as written to gt.txt, so truth computed here equals truth recomputed from the file.
    xyxy = np.round(np.stack([ax - w / 2, ay - h, ax + w / 2, ay], axis=1), 2)
    xyxy = nudge_off_boundaries(xyxy, zones)
    shown = (xyxy[:, 2] > 0) & (xyxy[:, 0] < spec.width) & (xyxy[:, 3] > 0) & (xyxy[:, 1] < spec.height)
    rows = np.flatnonzero(shown)
    # MOT ids 1..n in order of first appearance (rows are sorted by vehicle, then frame).
    seen = v[rows]
    shown_vehicles, first_row = np.unique(seen, return_index=True)
    ranked = shown_vehicles[np.lexsort((shown_vehicles, motion.frame[rows[first_row]]))]
    id_of = np.zeros(len(vehicles), np.int64)
    id_of[ranked] = np.arange(1, len(ranked) + 1)
    return _Boxes(rows, xyxy[rows], id_of[seen])


def _noise_patterns(spec: SceneSpec, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs (add, subtract) of uint8 images whose difference is Gaussian noise of ``noise_sigma``."""
    patterns = []
    for _ in range(NOISE_PATTERNS if spec.noise_sigma > 0 else 0):
        noise = np.round(rng.normal(0.0, spec.noise_sigma, (spec.height, spec.width, 3)))
        patterns.append((np.clip(noise, 0, 255).astype(np.uint8), np.clip(-noise, 0, 255).astype(np.uint8)))
    return patterns


@dataclass(frozen=True)
class _Placed:
    """A sprite resized to its box: colours (h, w, 3) float32, coverage (h, w, 1) float32 in [0, 1], and
    the pixels that count as the vehicle's (coverage >= 0.5) (h, w) bool; x0, y0: top-left pixel."""

    bgr: np.ndarray
    alpha: np.ndarray
    solid: np.ndarray
    x0: int
    y0: int


def _place(
    sprite: tuple[np.ndarray, np.ndarray], box: np.ndarray, cache: dict[int, tuple[tuple, _Placed]], vehicle: int
) -> _Placed:
    """Resize a sprite to a box (rounded to whole pixels), reusing the last resize of the same vehicle: on a
    straight lane its size does not change, and resizing dominates the cost of drawing."""
    x0, y0, x1, y1 = (int(np.floor(c + 0.5)) for c in box)
    w, h = max(1, x1 - x0), max(1, y1 - y0)
    key = (id(sprite[0]), w, h)
    cached = cache.get(vehicle)
    if cached is not None and cached[0] == key:
        fitted = cached[1]
    else:
        bgr = cv2.resize(sprite[0], (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
        alpha = cv2.resize(sprite[1], (w, h), interpolation=cv2.INTER_AREA)
        fitted = _Placed(bgr, alpha[..., None].astype(np.float32) / 255.0, alpha >= 128, 0, 0)
        cache[vehicle] = (key, fitted)
    return _Placed(fitted.bgr, fitted.alpha, fitted.solid, x0, y0)


def _paste(image: np.ndarray, label: np.ndarray, placed: _Placed, value: int) -> tuple[slice, slice] | None:
    """Blend a placed sprite over the image and mark its pixels ``value`` in ``label``; returns the part of
    the frame it covers (None when none)."""
    h, w = placed.solid.shape
    cx0, cy0 = max(placed.x0, 0), max(placed.y0, 0)
    cx1, cy1 = min(placed.x0 + w, label.shape[1]), min(placed.y0 + h, label.shape[0])
    if cx0 >= cx1 or cy0 >= cy1:
        return None
    inner = (slice(cy0 - placed.y0, cy1 - placed.y0), slice(cx0 - placed.x0, cx1 - placed.x0))
    frame_part = (slice(cy0, cy1), slice(cx0, cx1))
    a = placed.alpha[inner]
    region = image[frame_part]
    region[:] = (region * (1.0 - a) + placed.bgr[inner] * a + 0.5).astype(np.uint8)
    label[frame_part][placed.solid[inner]] = value
    return frame_part


def _render_video(
    spec: SceneSpec, path: Path, vehicles: list[Vehicle], motion: Motion, boxes: _Boxes, rng: np.random.Generator
) -> np.ndarray:
    """Write the video; returns the visibility (M,) of every shown row."""
    background = road_background(spec, rng)
    noise = _noise_patterns(spec, rng)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), spec.fps, (spec.width, spec.height))
    if not writer.isOpened():
        raise VideoError(f"{path}: OpenCV cannot write an MJPG video here")
    rows = boxes.motion_rows
    frame_of = motion.frame[rows]
    # Far vehicles (small anchor y) first, so nearer ones are drawn over them: that is the occlusion.
    order = np.lexsort((boxes.track_id, motion.anchor[rows, 1], frame_of))
    bounds = np.searchsorted(frame_of[order], np.arange(spec.frame_count + 1))
    visibility = np.zeros(len(rows))
    sprites: dict[int, VehicleSprites] = {}
    cache: dict[int, tuple[tuple, _Placed]] = {}
    label = np.zeros((spec.height, spec.width), np.int16)
    try:
        for f in range(spec.frame_count):
            image = background.copy()
            members = order[bounds[f] : bounds[f + 1]]
            for m in members:  # shadows lie on the road, under every vehicle
                x0, y0, x1, y1 = boxes.xyxy[m]
                axes = (max(1, int((x1 - x0) * 0.5)), max(2, int((y1 - y0) * 0.07)))
                cv2.ellipse(image, (int((x0 + x1) / 2), int(y1)), axes, 0, 0, 360, SHADOW, -1, cv2.LINE_AA)
            label.fill(0)
            drawn = []
            for k, m in enumerate(members):
                veh = int(motion.vehicle[rows[m]])
                if veh not in sprites:
                    sprites[veh] = vehicle_sprites(vehicles[veh])
                sprite = sprites[veh].view(float(motion.heading[rows[m]]))
                placed = _place(sprite, boxes.xyxy[m], cache, veh)
                part = _paste(image, label, placed, k + 1)
                own = 0 if part is None else int(np.count_nonzero(label[part] == k + 1))
                drawn.append((m, k + 1, part, own))
            for m, value, part, own in drawn:  # what is left of each vehicle once nearer ones are drawn
                if own:
                    visibility[m] = np.count_nonzero(label[part] == value) / own
            if noise:
                add, sub = noise[int(rng.integers(len(noise)))]
                image = cv2.subtract(cv2.add(image, add), sub)
            writer.write(image)
    finally:
        writer.release()
    return visibility


def _write_gt(
    path: Path,
    spec: SceneSpec,
    frame: np.ndarray,
    track_id: np.ndarray,
    xyxy: np.ndarray,
    cls: np.ndarray,
    visibility: np.ndarray,
) -> None:
    clipped = np.clip(xyxy, 0, [spec.width, spec.height, spec.width, spec.height])
    order = np.lexsort((track_id, frame))
    with path.open("w") as out:
        for i in order:
            x1, y1, x2, y2 = clipped[i]
            out.write(
                f"{frame[i] + 1},{track_id[i]},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},1,"
                f"{cls[i]},{visibility[i]:.4f},-1\n"
            )


def _track_summaries(
    spec: SceneSpec,
    vehicles: list[Vehicle],
    paths: dict[str, RoadPath],
    motion: Motion,
    boxes: _Boxes,
    visibility: np.ndarray,
) -> list[dict]:
    """One dict per MOT id: class, route, where it entered and left, its rows, stop, fastest step."""
    rows = boxes.motion_rows
    veh, frame = motion.vehicle[rows], motion.frame[rows]
    step = np.concatenate([np.hypot(*np.diff(motion.anchor[rows], axis=0).T), [0.0]])
    step[np.append(veh[1:] != veh[:-1], True)] = 0.0  # no step from a vehicle's last row to the next vehicle
    tracks = []
    for tid in np.unique(boxes.track_id):
        sel = np.flatnonzero(boxes.track_id == tid)
        vehicle = vehicles[int(veh[sel[0]])]
        path = paths[vehicle.path]
        tracks.append(
            {
                "id": int(tid),
                "class": CLASS_NAMES[vehicle.cls],
                "route": vehicle.path,
                "entry": "east" if path.points[0, 0] > path.points[-1, 0] else "west",
                "exit": path.exit,
                "first_frame": int(frame[sel].min()),
                "last_frame": int(frame[sel].max()),
                "n_rows": int(len(sel)),
                "stops": vehicle.stop_frames > 0,
                "stop_s": round(vehicle.stop_frames / spec.fps, 3),
                "max_step_px": round(float(step[sel].max()), 2),
                "mean_visibility": round(float(visibility[sel].mean()), 4),
            }
        )
    return tracks


def render_scene(spec: SceneSpec, out_dir: Path, camera: str = "synth", start: datetime = DEFAULT_START) -> SceneFiles:
    """Simulate and render one clip with its ground truth into ``out_dir`` (created if needed).

    ``camera`` (letters, digits, ``_``, ``-``) and ``start`` (naive UTC; an aware time is converted) go into
    the video's file name and the camera file. Deterministic: the same spec, camera and start give the same
    files.
    """
    if start.tzinfo is not None:
        start = start.astimezone(UTC).replace(tzinfo=None)
    if not re.fullmatch(r"[A-Za-z0-9_-]+", camera):
        raise ValueError(f"camera id {camera!r}: use letters, digits, '_' and '-' only")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    traffic_seed, look_seed = np.random.SeedSequence(spec.seed).spawn(2)
    vehicles, paths, motion = simulate(spec, np.random.default_rng(traffic_seed))
    zones = zones_config(spec, camera)
    boxes = _boxes(spec, vehicles, motion, zones)
    files = SceneFiles(
        out_dir,
        out_dir / f"{camera}_{start:%Y%m%dT%H%M%S}.avi",
        out_dir / "gt.txt",
        out_dir / "zones.yaml",
        out_dir / "truth.json",
    )
    visibility = _render_video(spec, files.video, vehicles, motion, boxes, np.random.default_rng(look_seed))

    rows = boxes.motion_rows
    frame = motion.frame[rows]
    veh = motion.vehicle[rows]
    cls = np.array([v.cls for v in vehicles], np.int64)[veh]
    _write_gt(files.gt, spec, frame, boxes.track_id, boxes.xyxy, cls, visibility)
    files.zones.write_text(yaml.safe_dump(zones, sort_keys=False, default_flow_style=None))

    # Truth wants rows sorted by track, then frame; Motion rows are sorted by vehicle, then frame.
    order = np.lexsort((frame, boxes.track_id))
    anchors = np.stack([(boxes.xyxy[:, 0] + boxes.xyxy[:, 2]) / 2, boxes.xyxy[:, 3]], axis=1)[order]
    truth = scene_truth(
        boxes.track_id[order],
        frame[order],
        boxes.xyxy[order],
        cls[order],
        zones,
        spec.fps,
        spec.frame_count,
        ground_from_image(spec, anchors),
    )
    tracks = _track_summaries(spec, vehicles, paths, motion, boxes, visibility)
    document = {
        "camera": camera,
        "video": files.video.name,
        "recorded_at": start.isoformat(),
        "fps": spec.fps,
        "frame_count": spec.frame_count,
        "frame_size": [spec.width, spec.height],
        "spec": asdict(spec),
        "conventions": " ".join(TRUTH_CONVENTIONS.split()),
        "gt_rows": int(len(rows)),
        "tracks": tracks,
        **truth,
    }
    files.truth.write_text(json.dumps(document, indent=1))
    return files


def noisy_detections(
    gt_path: Path, out_path: Path, drop: float = 0.1, jitter_px: float = 2.0, seed: int = 0, min_visibility: float = 0.0
) -> Path:
    """A MOTChallenge detections file ``frame,-1,x,y,w,h,score,class,-1,-1`` made from ground truth.

    Each gt box is dropped with probability ``drop`` (and always when its visibility is below
    ``min_visibility``), the survivors get Gaussian jitter of ``jitter_px`` on x, y, w and h (w, h >= 1 px,
    x, y >= 0) and a uniform random score in [0.6, 1.0]; the class is kept. Returns ``out_path``.
    """
    gt = read_mot(Path(gt_path))
    rng = np.random.default_rng(seed)
    keep = (rng.random(len(gt)) >= drop) & (gt.visibility >= min_visibility)
    rows = gt.select(keep)
    xywh = rows.xywh + rng.normal(0.0, jitter_px, rows.xywh.shape)
    xywh[:, :2] = np.maximum(xywh[:, :2], 0.0)
    xywh[:, 2:] = np.maximum(xywh[:, 2:], 1.0)
    xyxy = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]], axis=1)
    score = rng.uniform(0.6, 1.0, len(rows))
    write_mot(out_path, rows.frame, np.full(len(rows), -1), xyxy, score, rows.cls)
    return Path(out_path)
