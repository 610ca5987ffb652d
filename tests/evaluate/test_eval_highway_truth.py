"""The crossings of CDnet's highway sequence (tests/data/highway_crossings.csv, see tests/data/README.md) agree with
its camera file (tests/data/highway.yaml) and with CDnet's hand-labelled masks: the truth ``count_accuracy.py
--only lowres`` uses."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.camera_file import load_zones

DATA = Path(__file__).resolve().parents[1] / "data"
FIRST_SCORED = 469
"""0-based frame of in000470.jpg, the first frame CDnet's masks label (its temporalROI.txt)."""


def read_truth() -> list[dict[str, str]]:
    with (DATA / "highway_crossings.csv").open(newline="") as file:
        reader = csv.DictReader(file)
        assert reader.fieldnames == ["line", "direction", "frame", "class"]
        return list(reader)


@pytest.fixture(scope="module")
def sequence(shared_data: Path) -> Path:
    return shared_data / "cdnet-highway" / "highway"


def test_truth_names_the_camera_files_line_and_one_direction() -> None:
    (line,) = load_zones(DATA / "highway.yaml").lines
    rows = read_truth()
    assert {(row["line"], row["direction"]) for row in rows} == {(line.id, line.directions[0])}
    assert {row["class"] for row in rows} <= {"car", "van", "truck", "bus", "motorcycle"}
    frames = [int(row["frame"]) for row in rows]
    assert frames == sorted(frames) and len(frames) == 23


def test_truth_lies_in_the_labelled_frames_and_fits_the_sequence(sequence: Path) -> None:
    images = sorted((sequence / "input").glob("in*.jpg"))
    first, last = (int(v) for v in (sequence / "temporalROI.txt").read_text().split())
    assert (len(images), first - 1) == (1700, FIRST_SCORED)
    height, width = cv2.imread(str(images[0])).shape[:2]
    assert load_zones(DATA / "highway.yaml").frame_size == (width, height)
    assert all(FIRST_SCORED <= int(row["frame"]) < last for row in read_truth())


def test_each_crossing_is_a_vehicle_of_the_masks_reaching_the_line_then(sequence: Path) -> None:
    """At each truth frame (+-2) a moving-object region of CDnet's mask (value 255) touches the line's row inside
    the line, absent from that stretch of the row 8 frames earlier: a vehicle's front arriving, not one passing."""
    (line,) = load_zones(DATA / "highway.yaml").lines
    (x0, y), (x1, _) = line.points

    def on_row(frame: int) -> np.ndarray:
        mask = cv2.imread(str(sequence / "groundtruth" / f"gt{frame + 1:06d}.png"), cv2.IMREAD_GRAYSCALE)
        return np.flatnonzero(mask[int(y), int(x0) : int(x1)] == 255)

    for row in read_truth():
        frame = int(row["frame"])
        arrived = [set(on_row(f).tolist()) for f in range(frame - 2, frame + 3)]
        before = set(on_row(frame - 8).tolist())
        assert any(len(now - before) >= 15 for now in arrived), row
