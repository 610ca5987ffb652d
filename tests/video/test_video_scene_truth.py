"""The synthetic scene's own truth code on hand-made tracks, where the answer is known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from app.video.scene_truth import inside_polygon, nudge_off_boundaries, scene_truth

ZONES = {
    "lines": [
        {"id": "v", "points": [[50, 100], [50, 0]], "directions": ["eastbound", "westbound"]},
        {"id": "bent", "points": [[0, 60], [40, 60], [40, 90]], "directions": ["southbound", "northbound"]},
    ],
    "polygons": [
        {"id": "west", "points": [[0, 0], [20, 0], [20, 100], [0, 100]], "roles": ["origin", "destination"]},
        {"id": "east", "points": [[80, 0], [100, 0], [100, 100], [80, 100]], "roles": ["origin", "destination"]},
        {"id": "mid", "points": [[40, 0], [60, 0], [60, 100], [40, 100]], "roles": ["dwell"]},
    ],
}


def _rows(*tracks: tuple[int, int, list[tuple[float, float]], int]):
    """Rows (track_id, frame, xyxy, cls) from tracks given as (id, first frame, anchors, class); boxes 10 x 8."""
    tid, frame, xyxy, cls = [], [], [], []
    for track_id, first, anchors, c in tracks:
        for k, (x, y) in enumerate(anchors):
            tid.append(track_id)
            frame.append(first + k)
            xyxy.append([x - 5, y - 8, x + 5, y])
            cls.append(c)
    return np.array(tid), np.array(frame), np.array(xyxy, float), np.array(cls)


def test_an_eastbound_track_crosses_once_and_moves_west_to_east() -> None:
    xs = [5.0, 15.0, 30.0, 45.0, 47.0, 47.0, 47.0, 55.0, 70.0, 85.0, 95.0]
    truth = scene_truth(*_rows((1, 0, [(x, 50.0) for x in xs], 2)), ZONES, fps=10.0, frame_count=20)
    assert truth["line_counts"]["v"]["eastbound"] == {"car": 0, "bus": 0, "truck": 1, "van": 0}
    assert truth["line_counts"]["v"]["westbound"]["truck"] == 0
    assert [(e["line"], e["direction"], e["frame"]) for e in truth["line_crossings"]] == [("v", "eastbound", 7)]
    mid = [v for v in truth["zone_visits"] if v["zone"] == "mid"]
    assert len(mid) == 1 and (mid[0]["enter_frame"], mid[0]["exit_frame"], mid[0]["dwell_s"]) == (3, 7, 0.4)
    assert truth["dwell"] == mid
    assert truth["movements"] == [
        {"track_id": 1, "from": "west", "to": "east", "class": "truck", "start_s": 0.0, "end_s": 1.0}
    ]
    assert truth["od_matrix"] == {"west": {"east": 1}}


def test_a_westbound_track_still_inside_at_the_end_is_truncated() -> None:
    truth = scene_truth(*_rows((4, 5, [(70.0, 50.0), (55.0, 50.0), (45.0, 50.0)], 0)), ZONES, 10.0, 8)
    assert [e["direction"] for e in truth["line_crossings"]] == ["westbound"]
    mid = truth["dwell"][0]
    assert mid["truncated"] and not mid["starts_inside"] and mid["exit_frame"] == 7
    assert truth["movements"] == []  # it reached no zone with an origin role


def test_a_step_past_the_end_of_a_line_does_not_cross_it() -> None:
    truth = scene_truth(*_rows((2, 0, [(45.0, 120.0), (55.0, 120.0)], 0)), ZONES, 10.0, 2)
    assert not [e for e in truth["line_crossings"] if e["line"] == "v"]


def test_a_polyline_counts_its_bent_segment_and_its_direction_names() -> None:
    # Down through the horizontal part (its left, upper side, to the right): the first name.
    down = (1, 0, [(20.0, 50.0), (20.0, 70.0)], 0)
    # Leftwards through the vertical part drawn downwards: its left is the image's right, so moving left
    # goes from left to right: the first name again.
    left = (2, 0, [(45.0, 80.0), (35.0, 80.0)], 0)
    # And back up through the horizontal part: the second name.
    up = (3, 0, [(10.0, 70.0), (10.0, 50.0)], 0)
    truth = scene_truth(*_rows(down, left, up), ZONES, 10.0, 2)
    bent = {(e["track_id"], e["direction"]) for e in truth["line_crossings"] if e["line"] == "bent"}
    assert bent == {(1, "southbound"), (2, "southbound"), (3, "northbound")}


def test_inside_polygon_even_odd_on_a_concave_shape() -> None:
    u_shape = np.array([[0, 0], [30, 0], [30, 30], [20, 30], [20, 10], [10, 10], [10, 30], [0, 30]], float)
    points = np.array([[5, 20], [15, 20], [25, 20], [15, 5], [40, 5]], float)
    assert inside_polygon(points, u_shape).tolist() == [True, False, True, True, False]


def test_anchors_on_a_boundary_are_nudged_off_it() -> None:
    xyxy = np.array([[45.0, 40.0, 55.0, 50.0], [10.0, 40.0, 30.0, 50.0], [1.0, 2.0, 3.0, 4.0]])
    moved = nudge_off_boundaries(xyxy, ZONES)
    assert moved[0].tolist() == pytest.approx([45.01, 40.0, 55.01, 50.0])  # anchor was on line v
    assert moved[1].tolist() == pytest.approx([10.01, 40.0, 30.01, 50.0])  # on the edge x = 20 of west
    assert moved[2].tolist() == xyxy[2].tolist()


def test_no_tracks_give_zero_counts() -> None:
    empty = np.zeros(0, np.int64)
    truth = scene_truth(empty, empty, np.zeros((0, 4)), empty, ZONES, 10.0, 5)
    assert truth["vehicles"]["total"] == 0
    assert truth["line_crossings"] == [] and truth["movements"] == [] and truth["od_matrix"] == {}
