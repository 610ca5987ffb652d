"""The real-footage class labels (tests/data/real_class_labels.csv, made by eye, see docs/classifier.md) are
well formed and fit the shared clips they name: the truth ``tests/benchmarks/real_class_benchmark.py`` scores."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import pytest

LABELS = Path(__file__).resolve().parents[1] / "data" / "real_class_labels.csv"
CLASSES = {"car", "van", "truck", "bus", "other"}
CLIPS = {
    "video1.avi": "videos/vehicle_detection_haarcascades/video1.avi",
    "video2.avi": "videos/vehicle_detection_haarcascades/video2.avi",
    "video03.avi": "videos/bgslibrary/video03.avi",
    "test.mp4": "videos/saoyan_vehiclecounting/test.mp4",
    "highway.avi": "cdnet-highway/highway/input",
}


def read_labels() -> list[dict[str, str]]:
    with LABELS.open(newline="") as file:
        reader = csv.DictReader(file)
        assert reader.fieldnames == ["video", "frame", "x1", "y1", "x2", "y2", "class", "track_id"]
        return list(reader)


def test_one_labelled_box_per_track_of_a_known_clip() -> None:
    rows = read_labels()
    assert {row["video"] for row in rows} == set(CLIPS)
    assert all(row["class"] in CLASSES for row in rows)
    tracks = [(row["video"], row["track_id"]) for row in rows]
    assert len(tracks) == len(set(tracks)), "one row per track"
    for row in rows:
        x1, y1, x2, y2 = (float(row[k]) for k in ("x1", "y1", "x2", "y2"))
        assert 0 <= x1 < x2 and 0 <= y1 < y2, row


def _frames_and_size(source: Path) -> tuple[int, tuple[int, int]]:
    if source.is_dir():  # an image sequence
        images = sorted(source.glob("*.jpg"))
        height, width = cv2.imread(str(images[0])).shape[:2]
        return len(images), (width, height)
    capture = cv2.VideoCapture(str(source))
    try:
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        return int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), size
    finally:
        capture.release()


@pytest.mark.parametrize("video", sorted(CLIPS))
def test_labelled_frames_and_boxes_lie_inside_the_clip(shared_data: Path, video: str) -> None:
    frames, (width, height) = _frames_and_size(shared_data / CLIPS[video])
    rows = [row for row in read_labels() if row["video"] == video]
    assert rows
    for row in rows:
        assert 0 <= int(row["frame"]) < frames, row
        assert float(row["x2"]) <= width + 1 and float(row["y2"]) <= height + 1, row
