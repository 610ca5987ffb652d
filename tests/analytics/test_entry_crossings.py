"""Vehicles first seen on or just past a count line (``entry_lookback_s``): counted once, never twice."""

from __future__ import annotations

from app.analytics.crossings import line_crossings
from app.analytics.zones import CountLine

from .helpers import line_path, summary, track_points

ACROSS = CountLine("across", ((100.0, 500.0), (1800.0, 500.0)), ("down", "up"))


def counted(tracks, lookback_s=0.4, **kw) -> list[tuple[int, str]]:
    points = track_points(tracks, **kw)
    found = line_crossings(points, summary(points), [ACROSS], "bottom_center", 3.0, lookback_s)
    return sorted(zip(found.track_id.tolist(), found.direction.tolist()))


def test_a_vehicle_born_just_past_the_line_and_moving_away_counts_once():
    # first seen 10 px below the line at 5 fps, driving down at 200 px/s
    born = {1: line_path((900, 510), (900, 910), 11)}
    assert counted(born, fps=5.0, t0={1: 3.0}) == [(1, "down")]
    assert counted(born, lookback_s=0.0, fps=5.0, t0={1: 3.0}) == []


def test_a_vehicle_born_on_the_line_counts_in_the_direction_it_moves_away():
    assert counted({1: line_path((900, 500), (900, 200), 11)}, fps=5.0, t0={1: 3.0}) == [(1, "up")]


def test_a_vehicle_born_far_from_the_line_is_counted_only_when_it_crosses():
    assert counted({1: line_path((900, 700), (900, 900), 11)}, fps=5.0, t0={1: 3.0}) == []
    assert counted({1: line_path((900, 300), (900, 700), 11)}, fps=5.0, t0={1: 3.0}) == [(1, "down")]


def test_a_track_that_starts_with_the_video_is_not_carried_back_before_it():
    # at t = 0 a vehicle already past the line crossed it during the previous video
    assert counted({1: line_path((900, 510), (900, 910), 11)}, fps=5.0) == []


def test_an_id_switch_on_the_line_counts_one_vehicle_once():
    # track 1 crosses and is lost 15 px past the line; track 2 picks the vehicle up 0.2 s later just past it
    a = line_path((900, 400), (900, 515), 6)
    b = line_path((900, 535), (900, 900), 10)
    found = counted({1: a, 2: b}, fps=5.0, t0={1: 2.0, 2: 3.2})
    assert found == [(1, "down")]


def test_a_following_vehicle_born_past_the_line_still_counts():
    # track 1 crosses and goes on; a second vehicle appears just past the line while track 1 is still tracked
    a = line_path((900, 400), (900, 900), 26)
    b = line_path((900, 510), (900, 800), 8)
    assert counted({1: a, 2: b}, fps=5.0, t0={1: 2.0, 2: 3.0}) == [(1, "down"), (2, "down")]
