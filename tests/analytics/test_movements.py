"""Turning movements and the origin-destination matrix on a hand-built junction."""

from __future__ import annotations

import numpy as np
import pytest

from app.analytics.movements import Movements, movements, od_matrix
from app.analytics.zones import Polygon

from .helpers import line_path, track_points


def square(zone_id, x, y, roles, size=100.0, classes=None):
    return Polygon(zone_id, ((x, y), (x + size, y), (x + size, y + size), (x, y + size)), roles, classes)


BOTH = ("origin", "destination")
# A cross junction: four approaches, each both origin and destination, and a car park that is only a destination.
WEST, EAST = square("west", 0, 450, BOTH), square("east", 900, 450, BOTH)
NORTH, SOUTH = square("north", 450, 0, BOTH), square("south", 450, 900, BOTH)
PARK = square("car_park", 1200, 1200, ("dwell", "destination"))
ENTRY, EXIT = square("entry", 0, 1200, ("origin",)), square("exit", 300, 1200, ("destination",))
ZONES = [WEST, EAST, NORTH, SOUTH, PARK, ENTRY, EXIT]
W, E, N, S, C = (50, 500), (950, 500), (500, 50), (500, 950), (500, 500)  # zone centres and the junction


def path(*stops, n=10):
    return np.concatenate([line_path(a, b, n) for a, b in zip(stops[:-1], stops[1:])])


TRACKS = {
    1: path(W, C, E),  # straight through
    2: path(W, C, N),  # left turn
    3: path(S, C, W),
    4: path(N, C, N),  # U-turn: leaves north and comes back
    5: path(N, (520, 60), (480, 40)),  # never leaves north: no movement
    6: path(W, C),  # origin, then lost in the junction: no movement (never reached a destination after leaving)
    7: path(E, C, W),
    8: path(C, (600, 600)),  # touches no zone
    9: path((350, 1250), (50, 1250)),  # through the exit-only zone, then the entry-only zone: wrong order
    10: path(E, C, (1250, 1250)),  # into the car park
    11: path(W, C, E),
}


def test_movements_on_a_junction():
    points = track_points(TRACKS)
    found = movements(points, {tid: (2 if tid == 11 else 0) for tid in TRACKS}, ZONES, "bottom_center")
    got = dict(zip(found.track_id.tolist(), zip(found.from_zone.tolist(), found.to_zone.tolist())))
    assert got == {
        1: ("west", "east"),
        2: ("west", "north"),
        3: ("south", "west"),
        4: ("north", "north"),
        7: ("east", "west"),
        10: ("east", "car_park"),
        11: ("west", "east"),
    }
    assert found.cls[found.track_id == 11].tolist() == [2]
    # start_t is the first origin point, end_t the last destination point.
    row = int(np.flatnonzero(found.track_id == 1)[0])
    assert found.start_t[row] == pytest.approx(0.0) and found.end_t[row] == pytest.approx(1.9)
    assert np.all(found.end_t > found.start_t)


def test_od_matrix():
    found = movements(track_points(TRACKS), {}, ZONES, "bottom_center")
    zone_ids, counts = od_matrix(found)
    assert zone_ids == ("car_park", "east", "north", "south", "west")
    matrix = {(zone_ids[i], zone_ids[j]): int(counts[i, j]) for i, j in zip(*np.nonzero(counts))}
    assert matrix == {
        ("west", "east"): 2,
        ("west", "north"): 1,
        ("south", "west"): 1,
        ("north", "north"): 1,
        ("east", "west"): 1,
        ("east", "car_park"): 1,
    }
    assert counts.sum() == len(found)
    order = ("west", "north", "east", "south", "car_park", "entry")
    zone_ids, counts = od_matrix(found, order)
    assert zone_ids == order and counts.shape == (6, 6) and counts[0, 2] == 2 and counts[5].sum() == 0
    with pytest.raises(ValueError, match="car_park"):
        od_matrix(found, ("west", "east"))
    assert od_matrix(Movements.empty())[1].shape == (0, 0)


def test_entry_then_exit_is_a_movement():
    found = movements(track_points({1: path((50, 1250), (350, 1250))}), {}, ZONES, "bottom_center")
    assert list(zip(found.from_zone, found.to_zone)) == [("entry", "exit")]


def test_overlapping_origins_take_the_first_in_file_order():
    big = square("big", 0, 0, ("origin",), size=1000)
    small = square("small", 0, 0, ("origin",), size=200)
    dest = square("dest", 1500, 0, ("destination",))
    points = track_points({1: path((100, 100), (1550, 50))})
    assert movements(points, {}, [big, small, dest], "bottom_center").from_zone.tolist() == ["big"]
    assert movements(points, {}, [small, big, dest], "bottom_center").from_zone.tolist() == ["small"]


def test_class_filter_on_zones():
    trucks_out = square("east", 900, 450, ("destination",), classes=("truck",))
    points = track_points({1: path(W, C, E), 2: path(W, C, E)})
    found = movements(points, {1: 2, 2: 0}, [WEST, trucks_out], "bottom_center")
    assert found.track_id.tolist() == [1]


def test_a_vehicle_first_tracked_just_past_its_origin_came_from_it():
    """The entry rule of line crossings, for origins: a car hidden by a truck as it comes out of the west approach
    is first tracked 20 px past the approach's zone (the demo lost 1 of its 17 east-west movements so)."""
    tracks = {
        1: path((120, 500), C, E),  # first seen past the west zone, at 420 px/s: 0.4 s back it was in it
        2: path((120, 500), C, E),  # the same, but in view from the video's start: not carried back
        3: np.linspace((120, 500), (129, 500), 20),  # 5 px/s, pulling away beside the zone: it stays out of it
        4: path((120, 500), C),  # came from the west, lost in the junction: still no destination
        5: path((350, 500), C, E),  # first seen 250 px past the zone: 0.4 s back is 170 px, not in it
    }
    t0 = {1: 3.0, 2: 0.0, 3: 3.0, 4: 3.0, 5: 3.0}
    points = track_points(tracks, t0=t0)
    assert len(movements(points, {}, ZONES, "bottom_center")) == 0  # the rule off
    found = movements(points, {}, ZONES, "bottom_center", entry_lookback_s=0.4)
    assert dict(zip(found.track_id.tolist(), zip(found.from_zone.tolist(), found.to_zone.tolist()))) == {
        1: ("west", "east")
    }
    assert found.start_t.tolist() == [pytest.approx(3.0)]  # its first point's time
    late = track_points(TRACKS, t0=dict.fromkeys(TRACKS, 3.0))  # none of them came from a zone unseen
    before, after = (movements(late, {}, ZONES, "bottom_center", entry_lookback_s=s) for s in (0.0, 0.4))
    assert len(after) == 7 and after.track_id.tolist() == before.track_id.tolist()
    assert after.from_zone.tolist() == before.from_zone.tolist() and after.to_zone.tolist() == before.to_zone.tolist()


def test_a_pixel_of_jitter_across_an_approachs_edge_is_no_u_turn():
    """A bus queued at the west zone's edge: one anchor a pixel outside, the next back in, then it drives off into
    the junction. That counted west -> west; a U-turn needs the track clearly out of the zone (the line rule's 3 px
    hold), as track 4 of the junction is."""
    x = [40, 60, 90, 99, 101, 99, 102, 140, 200, 260]  # west spans x 0-100
    queued = {1: np.array([(v, 500) for v in x], float), 4: TRACKS[4]}
    found = movements(track_points(queued), {}, ZONES, "bottom_center", min_outside_px=3.0)
    assert dict(zip(found.track_id.tolist(), found.from_zone.tolist())) == {4: "north"}
    assert movements(track_points(queued), {}, ZONES, "bottom_center").track_id.tolist() == [1, 4]  # no hold
