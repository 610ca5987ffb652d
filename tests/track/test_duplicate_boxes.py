"""Duplicate boxes of one vehicle (a det file made with class-aware NMS) before tracking (issue 28)."""

from __future__ import annotations

import dataclasses

import numpy as np

from app.config import tracker_preset
from app.track.tracker import Tracker
from app.values import Detections

COUNTING = tracker_preset("counting")
FPS = 10.0


def _suppressing(iou: float):
    return dataclasses.replace(COUNTING, association=dataclasses.replace(COUNTING.association, duplicate_iou=iou))


def _track(config, frames: list[tuple[list[list[float]], list[float], list[int]]]):
    tracker = Tracker(config)
    for i, (boxes, conf, cls) in enumerate(frames):
        tracker.update(Detections.from_arrays(np.reshape(boxes, (-1, 4)), conf, cls), i, i / FPS)
    return tracker.finish()


def _car_and_truck_box(seconds: float = 2.0):
    """One vehicle moving right, each frame a car box (0.9) and a slightly larger truck box (0.6) on it."""
    frames = []
    for i in range(int(seconds * FPS)):
        x = 50.0 + 6.0 * i
        frames.append(([[x, 100, x + 40, 130], [x - 1, 99, x + 41, 131]], [0.6, 0.9], [7, 2]))
    return frames


def test_two_boxes_of_different_classes_on_one_vehicle_start_two_tracks_without_the_rule():
    _, summary = _track(COUNTING, _car_and_truck_box())
    assert len(summary) == 2


def test_the_lower_scored_of_two_overlapping_boxes_is_dropped_whatever_its_class():
    points, summary = _track(_suppressing(0.7), _car_and_truck_box())
    assert len(summary) == 1
    assert set(points.cls.tolist()) == {2}  # the best box's class
    assert np.allclose(points.conf, 0.9)


def test_two_vehicles_side_by_side_overlapping_less_both_keep_their_tracks():
    frames = []
    for i in range(int(2 * FPS)):
        x = 50.0 + 6.0 * i
        frames.append(([[x, 100, x + 40, 130], [x + 20, 100, x + 60, 130]], [0.6, 0.9], [7, 2]))  # IoU 1/3
    _, summary = _track(_suppressing(0.7), frames)
    assert len(summary) == 2


def test_the_rule_is_off_in_both_presets():
    assert COUNTING.association.duplicate_iou == 0.0
    assert tracker_preset("paper").association.duplicate_iou == 0.0
