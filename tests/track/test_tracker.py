"""Tracker lifecycle: n_init, max_age, tentative deletion, ids, the class vote and what finish() returns."""

from __future__ import annotations

import numpy as np
import pytest

from app.config import AssociationConfig, LifecycleConfig, TrackerConfig
from app.track.tracker import Tracker
from app.values import Detections


def dets(*boxes, conf=0.9, cls=0) -> Detections:
    n = len(boxes)
    conf = np.broadcast_to(np.asarray(conf, np.float32), (n,))
    cls = np.broadcast_to(np.asarray(cls, np.int64), (n,))
    return Detections.from_arrays(np.asarray(boxes, np.float32).reshape(n, 4), conf, cls)


def box_at(frame: int, x0: float = 100.0, y0: float = 100.0, vx: float = 4.0) -> list[float]:
    return [x0 + vx * frame, y0, x0 + vx * frame + 60, y0 + 30]


def test_track_is_confirmed_after_n_init_hits_and_keeps_its_tentative_points():
    tracker = Tracker(TrackerConfig())  # n_init 6 (paper 5.1)
    outputs = [tracker.update(dets(box_at(f)), f, f / 10) for f in range(8)]
    assert [len(o) for o in outputs] == [0, 0, 0, 0, 0, 1, 1, 1]
    assert outputs[5].track_id.tolist() == [1]
    np.testing.assert_allclose(outputs[5].xyxy[0], box_at(5))  # the observation, not the Kalman state
    points, summary = tracker.finish()
    assert points.frame.tolist() == list(range(8))
    assert summary.track_id.tolist() == [1] and summary.n_points.tolist() == [8]
    np.testing.assert_allclose(points.xyxy, np.array([box_at(f) for f in range(8)], np.float32))
    np.testing.assert_allclose(points.t_seconds, np.arange(8) / 10)


def test_n_init_one_confirms_at_birth():
    out = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=1))).update(dets(box_at(0)), 0, 0.0)
    assert out.track_id.tolist() == [1]


def test_tentative_track_dies_at_its_first_miss_and_never_takes_an_id():
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=3)))
    for f in (0, 1):
        tracker.update(dets(box_at(f)), f, f / 10)
    tracker.update(Detections.empty(), 2, 0.2)
    assert tracker.tracks == ()
    for f in range(3, 7):
        tracker.update(dets(box_at(f)), f, f / 10)
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1]  # ids are dense: the dead tentative track used none
    assert points.frame.tolist() == [3, 4, 5, 6]


def test_confirmed_track_survives_max_age_misses_and_is_deleted_after():
    config = TrackerConfig(lifecycle=LifecycleConfig(n_init=2, max_age=3))
    tracker = Tracker(config)
    for f in range(4):
        tracker.update(dets(box_at(f)), f, f / 10)
    for f in range(4, 7):  # three missed frames: still alive, predicted along its motion
        tracker.update(Detections.empty(), f, f / 10)
    assert len(tracker.tracks) == 1
    out = tracker.update(dets(box_at(7)), 7, 0.7)
    assert out.track_id.tolist() == [1]

    for f in range(8, 12):  # four missed frames: deleted, moved to the finished list
        tracker.update(Detections.empty(), f, f / 10)
    assert tracker.tracks == ()
    for f in range(12, 15):
        out = tracker.update(dets(box_at(f)), f, f / 10)
    assert out.track_id.tolist() == [2]  # a new track, not a resurrection
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1, 2]
    assert summary.first_frame.tolist() == [0, 12] and summary.last_frame.tolist() == [7, 14]
    assert points.frame[points.track_id == 1].tolist() == [0, 1, 2, 3, 7]


def test_detections_below_min_conf_are_dropped_at_the_input():
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=1), association=AssociationConfig(min_conf=0.5)))
    out = tracker.update(dets(box_at(0), box_at(0, y0=300), conf=[0.49, 0.5]), 0, 0.0)
    assert len(out) == 1 and out.conf.tolist() == [0.5]
    assert len(tracker.tracks) == 1


def test_class_is_the_confidence_weighted_vote_not_the_last_detection():
    classes = [0, 2, 2, 0, 2, 2, 0, 2]
    confs = [0.95, 0.55, 0.55, 0.95, 0.55, 0.55, 0.95, 0.55]  # class 0: 2.85, class 2: 2.75
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=2)))
    for f, (c, p) in enumerate(zip(classes, confs)):
        out = tracker.update(dets(box_at(f), conf=p, cls=c), f, f / 10)
    assert out.cls.tolist() == [0]  # last detection was class 2
    points, summary = tracker.finish()
    assert summary.cls.tolist() == [0]
    assert points.cls.tolist() == classes  # the points keep each detection's own class
    assert summary.mean_conf[0] == pytest.approx(np.mean(confs))


def test_several_objects_with_noise_and_dropouts_keep_one_id_each():
    rng = np.random.default_rng(3)
    starts = np.array([[50, 50], [50, 150], [600, 250], [700, 350], [300, 450]], float)  # one lane each
    velocity = np.array([[5, 0], [4, 0.5], [-3, 0.2], [-6, -0.3], [2, 0]], float)
    tracker = Tracker(
        TrackerConfig(lifecycle=LifecycleConfig(n_init=3))
    )  # with 6, 15 % dropouts keep killing tentative tracks for a while
    truth_of_point = {}
    for f in range(80):
        centres = starts + f * velocity
        boxes = np.concatenate([centres - [30, 15], centres + [30, 15]], axis=1) + rng.normal(0, 1.0, (5, 4))
        seen = rng.random(5) > 0.15  # 15 % missed detections
        out = tracker.update(dets(*boxes[seen]), f, f / 10)
        for tid, box in zip(out.track_id, out.xyxy):
            obj = int(np.argmin(np.abs(boxes - box).sum(axis=1)))
            truth_of_point.setdefault(int(tid), set()).add(obj)
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1, 2, 3, 4, 5]
    assert all(len(objs) == 1 for objs in truth_of_point.values())  # no id switches
    assert sorted(next(iter(o)) for o in truth_of_point.values()) == [0, 1, 2, 3, 4]
    assert (summary.n_points > 55).all()


def test_finish_resets_the_tracker_for_the_next_video():
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=1)))
    tracker.update(dets(box_at(0)), 0, 0.0)
    tracker.finish()
    assert tracker.tracks == ()
    assert tracker.update(dets(box_at(0, y0=400)), 0, 0.0).track_id.tolist() == [1]


def test_empty_video_gives_empty_results():
    tracker = Tracker(TrackerConfig())
    assert len(tracker.update(Detections.empty(), 0, 0.0)) == 0
    points, summary = tracker.finish()
    assert len(points) == 0 and len(summary) == 0 and summary.track_id.dtype == np.int64


def test_live_state_stays_bounded_on_a_long_video():
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=2, max_age=5)))
    for f in range(600):  # a new object every 20 frames, each visible for 30 frames
        boxes = [box_at(f - start, y0=10.0 * (start // 20)) for start in range(0, f + 1, 20) if f - start < 30]
        tracker.update(dets(*boxes), f, f / 10)
        assert len(tracker.tracks) <= 3
    points, summary = tracker.finish()
    assert len(summary) == 30
    assert (summary.n_points[:-1] == 30).all() and summary.n_points[-1] == 20  # the last one is cut by the end


@pytest.mark.parametrize("kf", ["xywh", "xyah"])
def test_fast_vehicle_gets_one_confirmed_track_covering_all_its_frames(kf):
    # 25 px/frame at 10 fps on a 60 px box: the newborn's zero-velocity prediction overlaps the next detection
    # by IoU 35/85 = 0.41 < 1 - max_iou_distance, so only the tentative tracks' Mahalanobis stage can match it
    tracker = Tracker(TrackerConfig(kf=kf))  # paper defaults: n_init 6, max IoU distance 0.5
    outputs = [tracker.update(dets(box_at(f, x0=0.0, vx=25.0)), f, f / 10) for f in range(24)]
    assert [o.track_id.tolist() for o in outputs] == [[]] * 5 + [[1]] * 19  # confirmed at its 6th hit
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1]
    assert points.frame.tolist() == list(range(24))  # the tentative phase included: no frame lost


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_vehicles_with_jitter_in_adjacent_lanes_keep_one_track_each(seed):
    rng = np.random.default_rng(seed)
    tracker = Tracker(TrackerConfig())
    truth_of_point = {}
    for f in range(30):
        boxes = np.array([box_at(f, x0=0.0, y0=100.0, vx=25.0), box_at(f, x0=700.0, y0=140.0, vx=-22.0),
                          box_at(f - 4, x0=0.0, y0=180.0, vx=20.0)])  # fmt: skip
        boxes += rng.normal(0.0, 2.0, boxes.shape)
        out = tracker.update(dets(*boxes), f, f / 10)
        for tid, box in zip(out.track_id, out.xyxy):
            truth_of_point.setdefault(int(tid), set()).add(int(np.argmin(np.abs(boxes - box).sum(axis=1))))
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1, 2, 3]
    assert sorted(next(iter(o)) for o in truth_of_point.values()) == [0, 1, 2]
    assert all(len(o) == 1 for o in truth_of_point.values())  # no id switches
    assert summary.n_points.tolist() == [30, 30, 30]
