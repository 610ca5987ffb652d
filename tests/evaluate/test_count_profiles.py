"""``count_accuracy.py``'s profile of the tracks behind counted crossings: which touch the image's border, how long
they last, how sure their detections are, keyed by each crossing's extra cause."""

from __future__ import annotations

import numpy as np
import pytest

from app.analytics.crossings import LineCrossings
from app.evaluate.count_errors import CountError
from app.values import TrackPoints
from tests.benchmarks.count_accuracy import BORDER_PX, crossing_profiles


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
