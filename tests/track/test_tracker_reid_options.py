"""The tracker's appearance options: the appearance path's own motion gate, and crop skipping."""

from __future__ import annotations

import numpy as np
import pytest

from app.common.boxes import box_iou
from app.config import AppearanceConfig, LifecycleConfig, TrackerConfig
from app.track.crop_skipping import unambiguous_partners
from app.track.tracker import Tracker
from app.values import Detections
from tests.fake_embedders import TruthEmbedder

IMAGE = np.zeros((8, 8, 3), np.uint8)


def _dets(boxes) -> Detections:
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    return Detections.from_arrays(boxes, np.full(len(boxes), 0.9), np.zeros(len(boxes), np.int64))


def test_unambiguous_partners():
    tracks = np.array([[0, 0, 10, 10], [50, 0, 60, 10], [55, 0, 65, 10], [100, 0, 110, 10]], np.float32)
    dets = np.array([[1, 0, 11, 10], [52, 0, 62, 10], [101, 0, 111, 10], [108, 0, 118, 10], [300, 0, 310, 10]])
    # lone pair; two tracks on one detection; a track on two detections (twice); nothing near
    assert unambiguous_partners(tracks, dets, 0.6, 0.1).tolist() == [0, -1, -1, -1, -1]
    assert unambiguous_partners(tracks, dets[:1], 0.9, 0.1).tolist() == [-1]  # IoU 0.82 is not enough
    assert unambiguous_partners(tracks[:0], dets, 0.6, 0.1).tolist() == [-1] * 5


def stop_behind_an_occluder(embedder: TruthEmbedder | None, config: TrackerConfig) -> list[int]:
    """A vehicle drives at 8 px/frame, is hidden for 4 frames in which it stops, and shows again where it
    stopped: the constant-velocity prediction is then 32 px ahead (squared Mahalanobis distance 15.4, beyond
    the 0.95 gate of 9.49 but inside 0.9999's 23.5). Returns the track id on the vehicle in every output frame."""
    tracker = Tracker(config, embedder)
    ids = []
    for f in range(40):
        x = 100 + 8 * min(f, 19)
        truth = np.array([[x, 100, x + 60, 130]], np.float32)
        if embedder is not None:
            embedder.truth = truth
        out = tracker.update(_dets(truth if not 20 <= f < 24 else []), f, f / 10, IMAGE)
        ids += out.track_id.tolist()
    return ids


def test_the_appearance_gate_recovers_a_vehicle_the_motion_gate_loses():
    config = TrackerConfig(lifecycle=LifecycleConfig(n_init=3))
    assert len(set(stop_behind_an_occluder(None, config))) == 2  # motion only: a new id after the stop
    assert set(stop_behind_an_occluder(TruthEmbedder(), config)) == {1}
    narrow = TrackerConfig(
        lifecycle=LifecycleConfig(n_init=3), appearance=AppearanceConfig(reid_gating_chi2_quantile=0.95)
    )  # the motion-only gate for appearance too
    assert len(set(stop_behind_an_occluder(TruthEmbedder(), narrow))) == 2


def lone_vehicle(embedder: TruthEmbedder, config: TrackerConfig, n_frames: int = 40):
    tracker = Tracker(config, embedder)
    for f in range(n_frames):
        box = np.array([[100 + 4 * f, 100, 160 + 4 * f, 130]], np.float32)
        embedder.truth = box
        tracker.update(_dets(box), f, f / 10, IMAGE)
    return tracker.finish()


def test_skipping_embeds_a_lone_vehicle_while_tentative_then_every_refresh_frames():
    full = TruthEmbedder()
    points_full, _ = lone_vehicle(full, TrackerConfig(lifecycle=LifecycleConfig(n_init=3)))
    skipping = TruthEmbedder()
    points_skip, summary = lone_vehicle(
        skipping,
        TrackerConfig(
            lifecycle=LifecycleConfig(n_init=3), appearance=AppearanceConfig(reid_skip_iou=0.5, reid_refresh_frames=5)
        ),
    )
    assert full.crops == 40
    # frames 0-2 (tentative; confirmed at the third hit), then every 5th frame after the last feature: 7, ..., 37
    assert skipping.crops == 3 + 7
    np.testing.assert_array_equal(points_skip.track_id, points_full.track_id)
    np.testing.assert_array_equal(points_skip.xyxy, points_full.xyxy)
    assert summary.track_id.tolist() == [1]


def test_skipping_still_embeds_and_keeps_identities_where_vehicles_overlap():
    """A drives right and B left on nearly the same line; they meet, overlap and both turn back."""
    embedder = TruthEmbedder()
    tracker = Tracker(
        TrackerConfig(lifecycle=LifecycleConfig(n_init=3), appearance=AppearanceConfig(reid_skip_iou=0.5)), embedder
    )
    on_a, on_b, crops_while_apart, crops_while_overlapping = [], [], 0, 0
    for f in range(60):
        s = f if f <= 30 else 60 - f
        xa, xb = 20 + 4 * s, 20 + 4 * (60 - s)
        truth = np.array([[xa, 100, xa + 40, 130], [xb, 102, xb + 40, 132]], np.float32)
        embedder.truth = truth
        before = embedder.crops
        out = tracker.update(_dets(truth), f, f / 25, IMAGE)
        overlapping = box_iou(truth[:1], truth[1:])[0, 0] > 0 or abs(xa - xb) < 60
        if f > 10:
            crops_while_overlapping += (embedder.crops - before) * overlapping
            crops_while_apart += (embedder.crops - before) * (not overlapping)
        if len(out) == 2:
            obj = box_iou(out.xyxy, truth).argmax(axis=1)
            on_a.append(int(out.track_id[obj == 0][0]))
            on_b.append(int(out.track_id[obj == 1][0]))
    assert set(on_a) == {1} and set(on_b) == {2}
    assert crops_while_overlapping >= 2 * 8  # both boxes embedded in (nearly) every frame of the encounter
    assert crops_while_apart <= 0.5 * 2 * (49 - 8)


@pytest.mark.parametrize("skip_iou", [0.0, 0.5])
def test_motion_only_ignores_the_appearance_options(skip_iou):
    config = TrackerConfig(
        lifecycle=LifecycleConfig(n_init=3),
        appearance=AppearanceConfig(reid_skip_iou=skip_iou, reid_gating_chi2_quantile=0.9999),
    )
    assert len(set(stop_behind_an_occluder(None, config))) == 2  # the motion-only gate stays 0.95
