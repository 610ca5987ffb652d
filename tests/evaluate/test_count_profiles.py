"""``count_accuracy.py``'s profile of the tracks behind counted crossings (which touch the image's border, how long
they last, how sure their detections are, keyed by each crossing's extra cause), the counting rules it measures
beside the job's, and the KITTI count error without what KITTI's own evaluation ignores."""

from __future__ import annotations

import numpy as np
import pytest

from app.analytics.crossings import LineCrossings
from app.evaluate.count_errors import CountError
from app.values import TrackPoints
from tests.benchmarks.count_accuracy import BORDER_PX, count_error, crossing_profiles, kitti_rules_error


def _track(track_id: int, xs: list[float], conf: list[float], interpolated: list[bool]) -> TrackPoints:
    n = len(xs)
    xyxy = np.array([[x, 100.0, x + 40.0, 130.0] for x in xs], np.float32)
    return TrackPoints(
        np.full(n, track_id, np.int64), np.arange(n, dtype=np.int64), np.arange(n) / 10.0, xyxy,
        np.array(conf, np.float32), np.zeros(n, np.int64), np.array(interpolated, bool),
    )  # fmt: skip


def test_profiles_say_which_tracks_touch_the_border_and_name_each_crossings_cause():
    width, height = 400, 200
    from_border = _track(1, [BORDER_PX - 1.0, 100.0, 200.0, 300.0], [0.9] * 4, [False] * 4)
    inside = _track(2, [150.0, 180.0, 210.0], [0.6, 0.1, 0.8], [False, True, False])
    points = TrackPoints.concatenate([from_border, inside])
    found = LineCrossings(
        np.array([1, 2]), np.array(["a", "a"], object), np.array(["east", "east"], object), np.array([2, 1]),
        np.array([0.2, 0.1]), np.zeros(2, np.int64),
    )  # fmt: skip
    errors = [CountError("a", "east", "extra", "false_track", -1, 2, 1), CountError("a", "east", "missed",
                                                                                   "untracked", 7, -1, 1)]  # fmt: skip
    profiles = crossing_profiles(points, found, errors, width, height)
    assert profiles[0] == ("counted right", True, pytest.approx(0.3), pytest.approx(0.9))
    # the interpolated point's score (that of the detection before its gap) is left out of the mean
    assert profiles[1] == ("false_track", False, pytest.approx(0.2), pytest.approx(0.7))


def test_the_counting_rules_measured_beside_the_jobs():
    """``counted_under``: the job's rule equals the job's crossings; a mean path pulls a track's ends in (a track
    ending just past the line is no longer counted), a straight-line fit does not; a short track inside the image
    is dropped by ``no short track inside``, one from the border is not."""
    from app.analytics.crossings import line_crossings
    from app.analytics.zones import CountLine
    from app.values import TrackSummary
    from tests.benchmarks.count_accuracy import COUNT_RULES, SHORT_INSIDE_S, counted_under

    line = CountLine("a", ((200.0, 0.0), (200.0, 400.0)), ("east", "west"))
    # track 1 (9 points) from the border, its anchor 25 px a step, ends 23 px past the line; track 2 (11 points)
    # inside the image, 1 s long, crosses in its middle
    first = _track(1, [BORDER_PX - 2.0 + 25 * i for i in range(9)], [0.9] * 9, [False] * 9)
    second = _track(2, [101.0 + 20 * i for i in range(11)], [0.9] * 11, [False] * 11)
    points = TrackPoints.concatenate([first, second])
    summary = TrackSummary.from_points(points)
    size = (400, 200)

    def tracks(rule: str) -> list[int]:
        return sorted(counted_under(rule, points, summary, [line], "bottom_center", size).track_id.tolist())

    job = line_crossings(points, summary, [line], "bottom_center", 3.0, 0.4)
    assert tracks("the job's rule") == sorted(job.track_id.tolist()) == [1, 2]
    assert tracks("line-fit path +-0.5 s") == [1, 2]  # a straight path is its own fit
    assert tracks("mean path +-0.5 s") == [2]  # track 1's mean end stops short of the line
    assert second.t_seconds[-1] - second.t_seconds[0] < SHORT_INSIDE_S
    assert tracks("no short track inside") == [1]
    assert set(COUNT_RULES) >= {"the job's rule", "no entry rule", "tracks of >= 10 points", "10 px past the line"}
    assert tracks("tracks of >= 10 points") == [2]  # track 1 has 9


def _boxes(track_id: int, frames: list[int], height: float, x: float = 100.0) -> TrackPoints:
    n = len(frames)
    xyxy = np.array([[x, 100.0, x + 40.0, 100.0 + height]] * n, np.float32)
    return TrackPoints(
        np.full(n, track_id, np.int64), np.array(frames, np.int64), np.array(frames) / 10.0, xyxy,
        np.ones(n, np.float32), np.zeros(n, np.int64),
    )  # fmt: skip


def test_kitti_rules_leave_out_what_kitti_ignores_and_nothing_else():
    truth = TrackPoints.concatenate([_boxes(1, [10, 11], 30.0), _boxes(2, [20, 21], 20.0)])  # car 2 is 20 px high
    points = TrackPoints.concatenate([
        _boxes(5, [30, 31], 40.0), _boxes(6, [40, 41], 15.0), _boxes(7, [50, 51], 40.0, x=300.0),
        _boxes(8, [60, 61], 40.0), _boxes(9, [70, 71], 40.0),
    ])  # fmt: skip
    dontcare = _boxes(-1, [50], 60.0, x=290.0)  # holds track 7's box at frame 50
    errors = [
        CountError("a", "east", "missed", "untracked", 1, -1, 10),  # counts
        CountError("a", "east", "missed", "untracked", 2, -1, 20),  # under 25 px: KITTI ignores it
        CountError("a", "east", "extra", "false_track", -1, 5, 30),  # counts, but cancels a miss of a/east
        CountError("a", "west", "extra", "false_track", -1, 6, 40),  # under 25 px
        CountError("a", "west", "extra", "false_track", -1, 7, 50),  # inside a DontCare region
        CountError("b", "east", "extra", "ignored_vehicle", -1, 8, 60),  # on a van
        CountError("b", "east", "extra", "not_in_truth", 1, 9, 70),  # counts
    ]
    assert kitti_rules_error(errors, truth, points, dontcare) == 1  # b/east +1; a/east -1 +1 = 0
    # with nothing to leave out it is the plain count error: per line and direction, extras less misses
    kept = [
        CountError("a", "east", "missed", "untracked", 1, -1, 10),
        CountError("a", "west", "extra", "false_track", -1, 5, 30),
        CountError("a", "west", "extra", "left_vehicle", 1, 9, 70),
        CountError("b", "east", "extra", "fragment", 1, 8, 60),
    ]
    truth_counts = {("a", "east"): 2, ("a", "west"): 1, ("b", "east"): 0}
    counts = {("a", "east"): 1, ("a", "west"): 3, ("b", "east"): 1}
    assert kitti_rules_error(kept, truth, points, dontcare) == count_error(counts, truth_counts) == 4
