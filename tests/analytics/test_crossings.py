"""Line crossings on hand-built tracks: the SPEC direction sentence, polylines, U-turns, jitter, class filters."""

from __future__ import annotations

import numpy as np
import pytest

from app.analytics.crossings import distance_to_polyline, line_crossings, segment_intersections
from app.analytics.zones import CountLine

from .helpers import line_path, summary, track_points

ACROSS = CountLine("across", ((100.0, 500.0), (1800.0, 500.0)), ("down", "up"))
"""A line drawn left to right across the screen."""


def crossings_of(tracks, line=ACROSS, min_distance_px=3.0, classes=None, **kw):
    points = track_points(tracks, **kw)
    return line_crossings(points, summary(points, classes), [line], "bottom_center", min_distance_px)


def pairs(found) -> list[tuple[int, str]]:
    return list(zip(found.track_id.tolist(), found.direction.tolist()))


def test_spec_direction_sentence():
    """SPEC 6: for a line drawn left to right across the screen the upper side is its left and the first name
    means moving down."""
    found = crossings_of({1: line_path((900, 300), (900, 700), 21), 2: line_path((950, 700), (950, 300), 21)})
    assert sorted(pairs(found)) == [(1, "down"), (2, "up")]
    # Walked the other way (right to left) the upper side is its right: the first name now means moving up.
    reverse = CountLine("back", ACROSS.points[::-1], ("first", "second"))
    found = crossings_of({1: line_path((900, 300), (900, 700), 21)}, line=reverse)
    assert pairs(found) == [(1, "second")]


def test_crossing_time_and_frame_are_interpolated():
    # Anchor at y = 480 at t = 1.0 s (frame 10), y = 530 at t = 1.1 s (frame 11): the line y = 500 is 40% along.
    found = crossings_of({7: [[900, 400], [900, 480], [900, 530], [900, 600]]}, t0={7: 0.9})
    assert pairs(found) == [(7, "down")]
    assert found.t_seconds[0] == pytest.approx(1.04)
    assert found.frame[0] == 10  # 10.4 rounds to the nearest source frame
    assert found.line_id.tolist() == ["across"] and found.cls.tolist() == [0]


def test_fast_vehicle_jumping_over_the_line_is_counted():
    found = crossings_of({1: [[900, 100], [905, 900]]})
    assert pairs(found) == [(1, "down")]


def test_polyline_with_several_segments():
    zigzag = CountLine("zigzag", ((0, 500), (400, 300), (800, 500), (1200, 300)), ("in", "out"))
    tracks = {
        1: line_path((200, 100), (200, 700), 31),  # down through the first segment
        2: line_path((600, 700), (600, 100), 31),  # up through the second
        3: line_path((1000, 100), (1000, 700), 31),  # down through the third
        4: line_path((400, 100), (400, 700), 31),  # down exactly through the vertex (400, 300): once, not twice
        5: line_path((100, 380), (700, 380), 31),  # sideways through the first two segments: in, then out
        6: line_path((1400, 100), (1400, 700), 31),  # beside the line, never crossing it
    }
    found = crossings_of(tracks, line=zigzag)
    assert sorted(pairs(found)) == [(1, "in"), (2, "out"), (3, "in"), (4, "in"), (5, "in"), (5, "out")]


def test_step_touching_a_vertex_without_crossing_counts_nothing():
    vee = CountLine("vee", ((0, 0), (500, 500), (1000, 0)), ("a", "b"))
    found = crossings_of({1: [[300, 500], [500, 500], [700, 500], [900, 500]]}, line=vee)  # grazes the tip
    assert len(found) == 0


def test_u_turn_counts_once_each_way():
    path = np.r_[line_path((900, 300), (900, 700), 20), line_path((900, 700), (900, 300), 20)]
    found = crossings_of({3: path})
    assert pairs(found) == [(3, "down"), (3, "up")]
    assert found.t_seconds[0] < found.t_seconds[1]


def test_a_track_counts_once_per_line_and_direction():
    down, up = line_path((900, 300), (900, 700), 20), line_path((900, 700), (900, 300), 20)
    found = crossings_of({3: np.r_[down, up, down, up]})
    assert pairs(found) == [(3, "down"), (3, "up")]


def test_wiggle_on_the_line_counts_nothing():
    y = 500 + np.array([-2.0, 1.5, -1.0, 2.5, -2.5, 0.5, -0.5, 2.0, -1.0])
    wiggle = np.stack([np.full(len(y), 900.0), y], 1)
    assert len(crossings_of({1: wiggle})) == 0
    # Coming from far above, wiggling, and leaving upwards again: still nothing.
    approach = line_path((900, 300), (900, 495), 10)
    assert len(crossings_of({1: np.r_[approach, wiggle, approach[::-1]]})) == 0


def test_wiggle_then_leaving_counts_once_at_the_last_intersection():
    approach = line_path((900, 300), (900, 498), 12)
    wiggle = [[900, 501], [900, 499], [900, 502], [900, 498]]
    leave = line_path((900, 501), (900, 700), 10)
    path = np.r_[approach, wiggle, leave]
    found = crossings_of({1: path})
    assert pairs(found) == [(1, "down")]
    last_step = len(approach) + len(wiggle) - 1  # the step 498 -> 501 that opens the run that gets far
    assert found.t_seconds[0] == pytest.approx((last_step + 2 / 3) / 10.0)


def test_ending_on_the_line_does_not_count():
    assert len(crossings_of({1: line_path((900, 300), (900, 501), 20)})) == 0  # 1 px past, needs 3
    assert len(crossings_of({1: line_path((900, 300), (900, 504), 20)})) == 1
    assert len(crossings_of({1: line_path((900, 499), (900, 700), 20)})) == 0  # never clearly on the upper side


def test_zero_min_distance_counts_any_crossing():
    assert len(crossings_of({1: line_path((900, 499), (900, 501), 2)}, min_distance_px=0.0)) == 1


def test_tracks_are_not_joined_across_their_ends():
    # Track 1 ends above the line, track 2 starts below it: no step connects them.
    found = crossings_of({1: line_path((900, 300), (900, 400), 5), 2: line_path((900, 600), (900, 700), 5)})
    assert len(found) == 0


def test_class_filter_uses_the_track_vote_not_the_points():
    cars_only = CountLine("cars", ACROSS.points, ("down", "up"), classes=("car",))
    path = line_path((900, 300), (900, 700), 11)
    # Track 1 is a truck by vote though some of its detections said car; track 2 is a car.
    tracks = {1: path, 2: path + [50, 0]}
    points = track_points(tracks, cls={1: [0] * 6 + [2] * 5, 2: [2] * 11})
    found = line_crossings(points, summary(points, {1: 2, 2: 0}), [cars_only], "bottom_center", 3.0)
    assert pairs(found) == [(2, "down")] and found.cls.tolist() == [0]
    # Unknown-class tracks pass a line without a filter, not one with a filter.
    unknown = line_crossings(points, {}, [cars_only, ACROSS], "bottom_center", 3.0)
    assert unknown.line_id.tolist() == ["across", "across"] and unknown.cls.tolist() == [-1, -1]


def test_track_classes_as_an_array_per_track():
    points = track_points({5: line_path((900, 300), (900, 700), 11), 2: line_path((950, 700), (950, 300), 11)})
    found = line_crossings(points, np.array([3, 1]), [ACROSS], "bottom_center", 3.0)  # tracks 2, 5 in id order
    assert dict(zip(found.track_id.tolist(), found.cls.tolist())) == {2: 3, 5: 1}


def test_anchor_choice_matters():
    # The box is 30 px high: its top reaches the line 30 px later than its bottom.
    points = track_points({1: line_path((900, 400), (900, 520), 13)})
    assert len(line_crossings(points, {}, [ACROSS], "bottom_center", 3.0)) == 1
    assert len(line_crossings(points, {}, [ACROSS], "top_center", 3.0)) == 0


def test_several_lines_sorted_by_time():
    second = CountLine("second", ((100, 600), (1800, 600)), ("s", "n"))
    points = track_points({1: line_path((900, 300), (900, 700), 41), 2: line_path((800, 650), (800, 550), 11)})
    found = line_crossings(points, {}, [ACROSS, second], "bottom_center", 3.0)
    assert list(zip(found.track_id.tolist(), found.line_id.tolist(), found.direction.tolist())) == [
        (2, "second", "n"),
        (1, "across", "down"),
        (1, "second", "s"),
    ]
    assert np.all(np.diff(found.t_seconds) >= 0)


def test_empty_inputs():
    from app.values import TrackPoints

    assert len(line_crossings(TrackPoints.empty(), {}, [ACROSS], "bottom_center", 3.0)) == 0
    points = track_points({1: line_path((900, 300), (900, 700), 11)})
    assert len(line_crossings(points, {}, [], "bottom_center", 3.0)) == 0


def test_segment_intersections_and_distance_helpers():
    vertices = np.array([[0.0, 0.0], [10.0, 0.0]])
    starts, ends = np.array([[5.0, -5.0], [20.0, -5.0]]), np.array([[5.0, 5.0], [20.0, 5.0]])
    step, u, to_right = segment_intersections(starts, ends, vertices)
    assert step.tolist() == [0] and u.tolist() == [0.5] and to_right.tolist() == [True]
    d = distance_to_polyline(np.array([[5.0, 3.0], [13.0, 4.0], [-3.0, 0.0]]), vertices)
    assert d.tolist() == pytest.approx([3.0, 5.0, 3.0])
