"""Count errors by cause (app.evaluate.count_errors): a hand-made truth and output where each cause appears once."""

from __future__ import annotations

import numpy as np

from app.analytics.crossings import line_crossings
from app.analytics.zones import CountLine
from app.evaluate.count_errors import EXTRA_CAUSES, MISSED_CAUSES, classify_count_errors, tally
from tests.analytics.helpers import line_path, summary, track_points

ACROSS = CountLine("across", ((0.0, 500.0), (2000.0, 500.0)), ("down", "up"))
FPS, LOOKBACK_S = 10.0, 0.5


def down(x: float, k0: int = 0, k1: int = 40) -> np.ndarray:
    """Anchors of a vehicle driving down at x from y = 300 (step 0) to 700 (step 40), 10 px a frame: steps k0..k1."""
    return line_path((x, 300), (x, 700), 41)[k0 : k1 + 1]


def starts(ks: dict[int, int]) -> dict[int, float]:
    return {tid: 1.0 + k / FPS for tid, k in ks.items()}


def scene():
    """(truth points, truth crossings, ignored points, output points): truth vehicle g's output tracks are 100 + g."""
    slow = line_path((1600, 480), (1600, 530), 26)  # 2 px a frame, crosses at step 10
    truth_tracks = {
        1: down(200),
        2: down(300),
        3: down(400),
        4: down(500),
        5: down(600),
        6: down(640),
        7: down(900),
        8: down(1000),
        9: line_path((1100, 510), (1100, 700), 20),
        11: line_path((1400, 300), (1400, 490), 20),
        13: slow,
        14: down(1700),
        15: down(1800),
        16: down(1900, 0, 14),
    }
    truth_t0 = starts({g: 0 for g in truth_tracks} | {9: 21})
    truth_points = track_points(truth_tracks, FPS, truth_t0)
    truth = line_crossings(truth_points, summary(truth_points), [ACROSS], "bottom_center", 3.0, 0.0)
    ignored = track_points({1: down(1500)}, FPS, starts({1: 0}))
    clipped = down(1700).copy()
    clipped[:, 1] = np.minimum(clipped[:, 1], 498.0)  # the box stops short of the line while the vehicle goes on
    output_tracks = {
        101: down(200),  # counted right
        103: down(400, 0, 15),  # lost at y = 450, before the line
        104: down(500, 30, 40),  # first seen at y = 600: too far past the line for an entry
        106: down(640, 0, 23),  # vehicle 6, ends just past the line...
        105: down(600, 24, 40),  # ...so vehicle 5's entry right there is dropped as its continuation
        107: down(900)[::-1],  # drives up over vehicle 7, which drives down
        118: down(1000, 0, 26),
        108: down(1000, 14, 40),  # two fragments of vehicle 8 overlapping at the line
        109: line_path((1100, 510), (1100, 700), 20),  # vehicle 9 appears past the line: entry crossing
        110: down(1300),  # no vehicle
        111: line_path((1400, 300), (1400, 600), 31),  # follows vehicle 11 (stops at 490) and wanders on
        112: down(1500),  # a vehicle the truth ignores
        113: slow + [0.0, 10.0],  # 10 px ahead of vehicle 13 (IoU 0.5): crosses 5 frames early
        114: clipped,  # overlaps vehicle 14 on both sides of the line, never crosses
        115: np.concatenate([down(1800, 0, 23), [[1800, 515], [1800, 495], [1800, 480]]]),  # and back up at once
        116: down(1900),  # vehicle 16 is gone after y = 440; its box goes on over the line
    }
    output_t0 = starts(
        {
            101: 0,
            103: 0,
            104: 30,
            106: 0,
            105: 24,
            107: 0,
            118: 0,
            108: 14,
            109: 21,
            110: 0,
            111: 0,
            112: 0,
            113: 0,
            114: 0,
            115: 0,
            116: 0,
        }
    )
    return truth_points, truth, ignored, track_points(output_tracks, FPS, output_t0)


def test_each_cause_of_a_count_error_is_named_once():
    truth_points, truth, ignored, points = scene()
    errors = classify_count_errors(
        truth_points,
        truth,
        points,
        [ACROSS],
        "bottom_center",
        3.0,
        LOOKBACK_S,
        frame_tolerance=3,
        ignored_points=ignored,
    )
    assert tally(errors) == {**{f"missed {c}": 1 for c in MISSED_CAUSES}, **{f"extra {c}": 1 for c in EXTRA_CAUSES}}
    missed = {e.cause: e.truth_track for e in errors if e.kind == "missed"}
    assert missed == {
        "untracked": 2,
        "ended_before_line": 3,
        "born_past_line": 4,
        "entry_dropped": 5,
        "wrong_direction": 7,
        "off_time": 13,
        "tracked_not_counted": 14,
    }
    extra = {e.cause: e.track for e in errors if e.kind == "extra"}
    assert extra["fragment"] in (108, 118)
    assert {k: v for k, v in extra.items() if k != "fragment"} == {
        "wrong_direction": 107,
        "entry_extra": 109,
        "false_track": 110,
        "not_in_truth": 111,
        "ignored_vehicle": 112,
        "off_time": 113,
        "recrossed": 115,
        "left_vehicle": 116,
    }


def test_a_perfect_output_has_no_count_errors():
    truth_points, truth, _, _ = scene()
    assert classify_count_errors(truth_points, truth, truth_points, [ACROSS], "bottom_center", 3.0, 0.0) == []
