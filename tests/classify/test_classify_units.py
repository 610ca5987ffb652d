"""Crops, vote, split and checkpoint of the type classifier, on tiny hand-made inputs."""

from __future__ import annotations

import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from app import CLASS_NAMES
from app.classify.checkpoint import TypeClassifierCheckpoint, read_type_checkpoint, save_type_checkpoint
from app.classify.classifier import (
    BUS_MIN_AREA_RATIO,
    TrackCrops,
    TypeClassifier,
    median_vote,
    track_areas,
    video_track_crops,
)
from app.classify.crops import PAD_GREY, SEEK_GAP, frames_at, letterbox, pick_points, resolve_video
from app.classify.features import MIN_CALL_TRACKS
from app.classify.network import TypeNet
from app.classify.train import evaluate_tracks, split_tracks
from app.errors import WeightsError
from app.reid.crops import crops_to_tensor
from app.values import TrackPoints


def test_letterbox_keeps_the_box_shape():
    image = np.zeros((100, 200, 3), np.uint8)
    image[40:60, 20:80] = 255  # a box 60 wide, 20 high
    out = letterbox(image, np.array([20, 40, 80, 60]), 30)
    assert out.shape == (30, 30, 3)
    rows = np.flatnonzero((out == 255).all(axis=(1, 2)))
    assert len(rows) == 10 and (out[:10] == PAD_GREY).all() and (out[20:] == PAD_GREY).all()
    wide = letterbox(image, np.array([150, 90, 250, 120]), 16)  # clipped to the image: 50 x 10 px
    assert wide.shape == (16, 16, 3)


def test_pick_points_spreads_along_the_track_and_avoids_the_border():
    xyxy = np.array([[0, 10, 20, 30]] + [[10 + i, 10, 30 + i, 30] for i in range(9)], np.float32)
    conf = np.array([0.9] * 10, np.float32)
    picked = pick_points(xyxy, conf, 3, (100, 100))
    assert picked.tolist() == [1, 5, 9]  # not the first box, which touches x = 0
    assert pick_points(xyxy[:2], conf[:2], 3, (100, 100)).tolist() == [0, 1]
    assert pick_points(xyxy[:0], conf[:0], 3, (100, 100)).tolist() == []


def _numbered_video(path: Path, frames: int) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for i in range(frames):
        writer.write(np.full((48, 64, 3), i, np.uint8))
    writer.release()
    return path


def test_frames_at_decodes_only_the_asked_frames_grabbing_or_seeking(tmp_path):
    video = _numbered_video(tmp_path / "n.avi", SEEK_GAP + 40)
    wanted = [7, 3, 3, SEEK_GAP + 30, SEEK_GAP + 400]
    got = [(index, int(np.median(image))) for index, image in frames_at(video, np.array(wanted))]
    assert [g[0] for g in got] == [3, 7, SEEK_GAP + 30]
    assert all(abs(value - index) <= 2 for index, value in got)  # MJPG rounding


def test_resolve_video_takes_the_name_from_the_database_and_checks_the_size(tmp_path):
    video = tmp_path / "moved" / "c1_20240101T000000.avi"
    video.parent.mkdir()
    video.write_bytes(b"x" * 10)
    assert resolve_video("/old/place/c1_20240101T000000.avi", 10, video.parent) == video
    assert resolve_video("/old/place/c1_20240101T000000.avi", 11, video.parent) is None
    assert resolve_video(str(video), None, None) == video
    assert resolve_video("/old/place/missing.avi", None, video.parent) is None


def test_one_odd_crop_cannot_flip_a_track():
    # seven crops mildly sure of "car", one crop (a mislabelled frame, two vehicles in one box) certain of "van":
    # a confidence-weighted mean would give the track to "van" (2.68 against 2.52)
    probabilities = np.array([[0.6, 0.4]] * 7 + [[0.0, 1.0]] + [[0.2, 0.8], [0.3, 0.7]])
    track = np.array([0] * 8 + [1, 1])
    vote = median_vote(probabilities, track, 3)
    assert vote[0] == pytest.approx([0.6, 0.4])
    assert vote[1] == pytest.approx([0.25, 0.75])  # two crops: their mean
    assert vote[2].tolist() == [0.0, 0.0]  # no crop: no vote


def test_a_class_the_classifier_never_learnt_keeps_the_detector_answer():
    classifier = TypeClassifier(TypeNet(2), ("car", "van"), 32)
    probabilities = np.array([[0.02, 0.98]] * 3)
    detector = np.array([CLASS_NAMES.index("car"), CLASS_NAMES.index("bus"), CLASS_NAMES.index("truck")])
    assert classifier.decide(probabilities, detector, 0.7).tolist() == [CLASS_NAMES.index("van"), *detector[1:]]


def test_decide_keeps_the_detector_class_where_unsure_or_other():
    classifier = TypeClassifier(TypeNet(3), ("car", "van", "other"), 32)
    probabilities = np.array([[0.1, 0.9, 0.0], [0.45, 0.55, 0.0], [0.0, 0.05, 0.95], [0.95, 0.05, 0.0]])
    detector = np.array([0, 0, 2, 3])
    assert classifier.decide(probabilities, detector, 0.7).tolist() == [3, 0, 2, 0]


def test_split_holds_out_part_of_every_class():
    labels = np.array([0] * 8 + [1] * 4 + [2] * 1)
    held = split_tracks(labels, 0.25, seed=1)
    assert held[labels == 0].sum() == 2 and held[labels == 1].sum() == 1 and held[labels == 2].sum() == 0
    assert not split_tracks(labels, 0.0).any()
    evaluation = evaluate_tracks(np.array([0, 0, 1, 1]), np.array([0, 1, 1, 1]), ("car", "van"))
    assert evaluation.confusion.tolist() == [[1, 1], [0, 2]]
    assert evaluation.precision.tolist() == [1.0, 2 / 3] and evaluation.recall.tolist() == [0.5, 1.0]


def test_checkpoint_round_trip_and_refusals(tmp_path):
    model = TypeNet(2, width=4)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    path = save_type_checkpoint(
        TypeClassifierCheckpoint(("car", "van"), 32, 4, state, {"note": "x"}), tmp_path / "t.pt"
    )
    loaded = TypeClassifier.load(path)
    assert loaded.classes == ("car", "van") and loaded.input_size == 32
    crops = np.random.default_rng(0).integers(0, 255, (3, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = torch.softmax(model.eval()(crops_to_tensor(crops)), 1).numpy()
    assert np.allclose(loaded.crop_probabilities(crops), expected, atol=1e-6)

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "traffic-job-type-classifier", "payload": Evil()}, evil)
    with pytest.raises(WeightsError, match="pickled code"):
        read_type_checkpoint(evil)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(WeightsError, match="not a traffic-job type classifier"):
        read_type_checkpoint(other)
    (tmp_path / "junk.pt").write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(WeightsError, match="not a PyTorch zip"):
        read_type_checkpoint(tmp_path / "junk.pt")
    mismatched = save_type_checkpoint(TypeClassifierCheckpoint(("car", "van", "bus"), 32, 4, state), tmp_path / "m.pt")
    with pytest.raises(WeightsError, match="do not fit"):
        TypeClassifier.load(mismatched)


def test_a_bus_call_on_a_box_smaller_than_a_bus_is_decided_by_the_vote():
    # COCO calls white vans "bus": where the classifier learnt no bus, a box too small for a bus (against the
    # camera's typical vehicle at that spot) is decided by the vote; a bus-sized one, or one of unknown size, stays
    classifier = TypeClassifier(TypeNet(2), ("car", "van"), 32)
    bus, truck, van = (CLASS_NAMES.index(c) for c in ("bus", "truck", "van"))
    probabilities = np.array([[0.05, 0.95]] * 5 + [[0.4, 0.6]])
    detector = np.array([bus, bus, bus, bus, truck, bus])
    areas = np.log([2.0, BUS_MIN_AREA_RATIO * 1.2, np.nan, BUS_MIN_AREA_RATIO * 0.95, 1.2, 1.5])
    decided = classifier.decide(probabilities, detector, 0.7, areas).tolist()
    assert decided == [van, bus, bus, van, truck, bus]  # trucks have no such rule; an unsure vote keeps "bus"
    assert classifier.decide(probabilities, detector, 0.7).tolist() == detector.tolist()  # sizes unknown
    learnt_bus = TypeClassifier(TypeNet(3), ("car", "bus", "van"), 32)
    sure_van = np.array([[0.0, 0.05, 0.95]] * 2)
    assert learnt_bus.decide(sure_van, np.array([bus, bus]), 0.7, np.log([5.0, 1.5])).tolist() == [van, van]


def test_track_areas_are_the_median_log_area_of_each_track():
    size = np.log(np.array([[1.0, 2.0], [1.5, 2.0], [9.0, 9.0], [1.2, 1.0], [1.0, 1.0]], np.float32))
    crops = TrackCrops(np.zeros((5, 4, 4, 3), np.uint8), np.array([0, 0, 0, 1, 1]), ((1, 7), (1, 8), (1, 9)), size)
    assert track_areas(crops)[:2] == pytest.approx([np.log(3.0), np.log(1.2) / 2], abs=1e-6)  # 81x moves no median
    assert np.isnan(track_areas(crops)[2])  # no crop
    assert np.isnan(track_areas(TrackCrops(crops.crops, crops.track, crops.keys))).all()  # no sizes


def _grey_clip(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (96, 64))
    for _ in range(10):
        writer.write(np.full((64, 96, 3), 128, np.uint8))
    writer.release()
    return path


def test_each_crop_carries_the_detector_calls_of_its_whole_track(tmp_path):
    path = _grey_clip(tmp_path / "clip.avi")
    car, bus, truck = (CLASS_NAMES.index(c) for c in ("car", "bus", "truck"))
    first = [car, car, car, truck, truck, car, car, car, truck, car]  # the ninth point is interpolated
    second = [bus, car, bus, car, bus, car]
    points = TrackPoints(
        np.array([4] * 10 + [9] * 6), np.r_[np.arange(10), np.arange(6)], np.r_[np.arange(10), np.arange(6)] / 10,
        np.array([[10, 10, 40, 40]] * 10 + [[50, 20, 80, 50]] * 6, np.float32), np.full(16, 0.9, np.float32),
        np.array(first + second), np.array([False] * 8 + [True] + [False] * 7),
    )  # fmt: skip
    crops = video_track_crops(path, 1, points, (96, 64), 32, per_track=3)
    assert crops.keys == ((1, 4), (1, 9)) and crops.track.tolist() == [0, 0, 0, 1, 1, 1]
    assert crops.calls is not None  # two tracks, too few to centre on the video: the shares as they are
    assert np.allclose(crops.calls[:3], [2 / 9, 0.0]) and np.allclose(crops.calls[3:], [0.0, 0.5])
    only_second = video_track_crops(path, 1, points, (96, 64), 32, per_track=3, track_ids=np.array([9]))
    assert only_second.calls is not None and np.allclose(only_second.calls, [0.0, 0.5])


def test_the_calls_of_labelled_tracks_are_against_every_track_of_their_video(tmp_path):
    path = _grey_clip(tmp_path / "clip.avi")
    car, truck = CLASS_NAMES.index("car"), CLASS_NAMES.index("truck")
    n = MIN_CALL_TRACKS
    cls = np.full(3 * n, car)
    cls[:2] = truck  # track 0 called "truck" in 2 of its 3 detections, every other track "car"
    points = TrackPoints(
        np.repeat(np.arange(n), 3), np.tile(np.arange(3), n), np.tile(np.arange(3), n) / 10,
        np.tile(np.array([[10, 10, 40, 40]], np.float32), (3 * n, 1)), np.full(3 * n, 0.9, np.float32), cls,
    )  # fmt: skip
    crops = video_track_crops(path, 1, points, (96, 64), 32, per_track=2, track_ids=np.array([0, 5]))
    assert crops.keys == ((1, 0), (1, 5)) and crops.calls is not None
    mean = (2 / 3) / n
    assert np.allclose(crops.calls, [[2 / 3 - mean, 0.0]] * 2 + [[-mean, 0.0]] * 2, atol=1e-6)
