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
HIDDEN = 1633
"""The white SUV whose mask touches the car's before it through that car's roof sign (tests/data/README.md)."""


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


def _line_rows(sequence: Path) -> np.ndarray:
    """(frames, line length) bool: the moving-object pixels (mask value 255) of the line's row inside the line, for
    every frame CDnet labelled, the first at index 0 (frame :data:`FIRST_SCORED`)."""
    (line,) = load_zones(DATA / "highway.yaml").lines
    (x0, y), (x1, _) = (tuple(int(v) for v in point) for point in line.points)
    masks = sorted((sequence / "groundtruth").glob("gt*.png"))[FIRST_SCORED:]
    rows = [cv2.imread(str(mask), cv2.IMREAD_GRAYSCALE)[y, x0:x1] == 255 for mask in masks]
    return np.array(rows)


def test_each_crossing_is_a_vehicle_of_the_masks_reaching_the_line_then(sequence: Path) -> None:
    """At each truth frame (+-2) a moving-object region of CDnet's mask touches the line's row, absent from that
    stretch of the row 8 frames earlier: a vehicle's front arriving, not one passing."""
    rows = _line_rows(sequence)
    for row in read_truth():
        at = int(row["frame"]) - FIRST_SCORED
        assert 8 <= at < len(rows) - 2, row
        before = rows[at - 8]
        assert any((rows[f] & ~before).sum() >= 15 for f in range(at - 2, at + 3)), row


def test_the_truth_is_the_masks_arrivals_on_the_line_and_one_hidden_vehicle(sequence: Path) -> None:
    """The method of tests/data/README.md, again: each region of the line's row over time is a vehicle on the line
    (value 255, at least 20 pixels), and its crossing is the first frame at which it covers half its widest extent
    on the row. Those frames are the truth, all but the SUV at 1633, hidden in the region of the car before it."""
    rows = _line_rows(sequence)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(rows.astype(np.uint8), connectivity=8)
    arrivals, spans = [], []
    for i in range(1, count):
        if stats[i, cv2.CC_STAT_AREA] < 20:
            continue
        widths = (labels == i).sum(axis=1)
        arrivals.append(int(np.flatnonzero(widths >= 0.5 * widths.max())[0]) + FIRST_SCORED)
        top = stats[i, cv2.CC_STAT_TOP] + FIRST_SCORED
        spans.append((top, top + stats[i, cv2.CC_STAT_HEIGHT]))
    frames = [int(row["frame"]) for row in read_truth()]
    assert sorted(arrivals) == [f for f in frames if f != HIDDEN]
    assert any(start <= HIDDEN < end and arrival < HIDDEN - 10 for arrival, (start, end) in zip(arrivals, spans))
