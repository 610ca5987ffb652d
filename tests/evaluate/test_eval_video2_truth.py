"""The crossings of video2 labelled by eye (tests/data/video2_crossings.csv, see tests/data/README.md) agree with
its camera file (tests/data/video2.yaml) and with the clip: the truth ``count_accuracy.py --only video2`` uses."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import pytest

from app.camera_file import load_zones

DATA = Path(__file__).resolve().parents[1] / "data"
CLASSES = {"car", "van", "truck", "bus", "motorcycle"}


@pytest.fixture(scope="module")
def clip(shared_data: Path) -> Path:
    return shared_data / "videos" / "vehicle_detection_haarcascades" / "video2.avi"


def read_truth() -> list[dict[str, str]]:
    with (DATA / "video2_crossings.csv").open(newline="") as file:
        reader = csv.DictReader(file)
        assert reader.fieldnames == ["line", "direction", "frame", "class"]
        return list(reader)


def test_truth_names_the_camera_files_lines_and_directions() -> None:
    lines = {line.id: line.directions for line in load_zones(DATA / "video2.yaml").lines}
    rows = read_truth()
    assert {row["line"] for row in rows} == set(lines), "every line has crossings, and only the camera file's lines"
    for row in rows:
        assert row["direction"] in lines[row["line"]], row
        assert row["class"] in CLASSES, row
    for line in lines:
        directions = {row["direction"] for row in rows if row["line"] == line}
        assert len(directions) == 1, f"{line}: one carriageway, one direction of travel, got {directions}"


def test_truth_frames_and_frame_size_fit_the_clip(clip: Path) -> None:
    capture = cv2.VideoCapture(str(clip))
    try:
        frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        capture.release()
    assert frames == 750
    assert load_zones(DATA / "video2.yaml").frame_size == size
    assert all(0 <= int(row["frame"]) < frames for row in read_truth())
