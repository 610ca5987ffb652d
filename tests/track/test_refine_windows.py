"""The batch refinement in windows (``refine_window_s``) gives the points of one pass over the whole video, and
holds only a window's worth of tracks, not the video's."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from app.config import TrackerConfig, tracker_preset
from app.track.tracker import Tracker
from app.values import Detections, TrackPoints, TrackSummary

FPS = 10.0
WEAK = {
    "rescue_min_hits": 3,
    "rescue_min_s": 1.0,
    "rescue_min_density": 0.3,
    "link_max_distance": 2.0,
    "interpolate_max_gap_s": 1.0,
}
"""Refinement settings of a weak detector (with ``tentative_max_gap_s`` 0.45, :func:`for_weak_detector`)."""


def for_weak_detector(config: TrackerConfig) -> TrackerConfig:
    """``config`` for a weak detector: the batch birth on (:data:`WEAK`), tentative tracks surviving 0.45 s."""
    return replace(
        config,
        lifecycle=replace(config.lifecycle, tentative_max_gap_s=0.45),
        refinement=replace(config.refinement, **WEAK),
    )


def refined(config: TrackerConfig, **settings: float) -> TrackerConfig:
    """``config`` with these refinement settings."""
    return replace(config, refinement=replace(config.refinement, **settings))


def road(n_frames: int, seed: int, weak: bool = False) -> list[Detections]:
    """Detections of ``n_frames`` frames of a 640 x 360 road: a vehicle arriving every 1.5 s on average on one
    of four lanes, crossing in 4 to 8 s; some hidden for 0.5 to 1.5 s (fragments to link). ``weak``: a third of
    the boxes under the confirming confidence and a third of the frames missed (candidates for the batch
    birth), plus false boxes."""
    rng = np.random.default_rng(seed)
    per_frame: list[list[tuple]] = [[] for _ in range(n_frames)]
    for start in np.flatnonzero(rng.random(n_frames) < 1 / (1.5 * FPS)).tolist():
        n, lane = int(rng.uniform(4, 8) * FPS), int(rng.integers(0, 4))
        w, h = rng.uniform(50, 80), rng.uniform(30, 45)
        x = np.linspace(-w, 640, n) if lane % 2 == 0 else np.linspace(640, -w, n)
        y = 60 + 70 * lane
        seen = rng.random(n) > (0.33 if weak else 0.05)
        if rng.random() < 0.3:
            hidden = int(rng.integers(n // 4, n // 2))
            seen[hidden : hidden + int(rng.uniform(0.5, 1.5) * FPS)] = False
        conf = rng.uniform(0.3, 0.49, n) if weak else rng.uniform(0.6, 0.95, n)
        if weak:
            conf = np.where(rng.random(n) < 0.66, rng.uniform(0.55, 0.9, n), conf)
        for k in np.flatnonzero(seen).tolist():
            if start + k < n_frames:
                box = (x[k] + rng.normal(0, 1), y + rng.normal(0, 1), x[k] + w, y + h)
                per_frame[start + k].append((box, float(conf[k]), int(lane == 3)))
    if weak:
        for f in np.flatnonzero(rng.random(n_frames) < 0.05).tolist():
            box = tuple(rng.uniform(0, 600, 2)) + (0.0, 0.0)
            per_frame[f].append(((box[0], box[1], box[0] + 40, box[1] + 30), 0.6, 0))
    out = []
    for rows in per_frame:
        xyxy = np.array([r[0] for r in rows], np.float32).reshape(-1, 4)
        out.append(Detections(xyxy, np.array([r[1] for r in rows], np.float32), np.array([r[2] for r in rows])))
    return out


def run(config, frames: list[Detections], drain_every: int = 0) -> tuple[TrackPoints, TrackSummary, int, int]:
    """Points and summary of the whole sequence (drained parts joined), how many drains returned points, and
    the most points the tracker ever held."""
    tracker = Tracker(config)
    parts, drained, held = [], 0, 0
    for index, detections in enumerate(frames):
        tracker.update(detections, index, index / FPS)
        held = max(held, tracker.held_points)
        if drain_every and index % drain_every == drain_every - 1:
            part, _ = tracker.drain()
            drained += len(part) > 0
            parts.append(part)
    parts.append(tracker.finish()[0])
    points = TrackPoints.concatenate(parts)
    return points, TrackSummary.from_points(points), drained, held


def digest(points: TrackPoints, summary: TrackSummary) -> str:
    h = hashlib.sha256()
    for column in (
        points.track_id,
        points.frame,
        points.t_seconds,
        points.xyxy,
        points.conf,
        points.cls,
        points.interpolated,
        summary.track_id,
        summary.cls,
        summary.n_points,
        summary.mean_conf,
    ):
        h.update(np.ascontiguousarray(column).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("weak", [False, True], ids=["counting", "counting+batch-birth"])
def test_windows_give_the_points_of_one_pass(weak: bool) -> None:
    config = tracker_preset("counting")
    if weak:
        config = for_weak_detector(config)
    frames = road(600, seed=3, weak=weak)
    whole, whole_summary, _, _ = run(refined(config, window_s=1e9), frames)
    windowed, summary, drained, _ = run(refined(config, window_s=3.0), frames, drain_every=10)
    assert drained >= 10  # the video spans many windows, each handing tracks on
    assert whole.interpolated.any() and len(whole_summary) > 20  # fragments were linked
    if weak:  # and candidates were kept by the batch birth (into tracks, or as tracks of their own)
        assert digest(*run(refined(config, rescue_min_hits=0), frames)[:2]) != digest(whole, whole_summary)
    assert digest(windowed, summary) == digest(whole, whole_summary)


def test_finish_alone_gives_the_same_points_whatever_the_window() -> None:
    config = for_weak_detector(tracker_preset("counting"))
    frames = road(600, seed=5, weak=True)
    tracker = Tracker(refined(config, window_s=1e9))
    for index, detections in enumerate(frames):
        tracker.update(detections, index, index / FPS)
    one_pass = tracker.finish()
    tracker = Tracker(refined(config, window_s=2.5))
    for index, detections in enumerate(frames):
        tracker.update(detections, index, index / FPS)
    windows = tracker.finish()
    assert digest(*windows) == digest(*one_pass)


def test_memory_held_is_bounded_by_the_window_not_the_video() -> None:
    config = refined(tracker_preset("counting"), window_s=5.0)
    short, long = road(1000, seed=7), road(3000, seed=7)
    _, _, _, held_short = run(config, short, drain_every=10)
    points, _, _, held_long = run(config, long, drain_every=10)
    assert held_long < len(points) / 10
    assert held_long <= 1.5 * held_short
