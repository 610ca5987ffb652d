"""Zone visits: enter/exit times, dropouts bridged or splitting, truncated visits, roles and class filters."""

from __future__ import annotations

import numpy as np
import pytest

from app.analytics.dwell import zone_visits
from app.analytics.zones import Polygon
from app.values import TrackPoints

from .helpers import track_points

BAY = Polygon("bay", ((100.0, 100.0), (500.0, 100.0), (500.0, 400.0), (100.0, 400.0)), ("dwell",))
IN, OUT = (300.0, 250.0), (800.0, 250.0)


def path_of(*spans: tuple[tuple[float, float], int]) -> np.ndarray:
    """Anchors standing at a place for a number of samples, span after span."""
    return np.concatenate([np.tile(np.asarray(xy, float), (n, 1)) for xy, n in spans])


def visits_of(tracks, polygons=(BAY,), dropout_s=2.0, video_end_s=1000.0, **kw):
    return zone_visits(track_points(tracks, **kw), {}, list(polygons), "bottom_center", dropout_s, video_end_s)


def test_one_visit_enter_exit_dwell():
    found = visits_of({4: path_of((OUT, 10), (IN, 50), (OUT, 10))})  # 10 fps: inside from 1.0 s to 5.9 s
    assert found.track_id.tolist() == [4] and found.zone_id.tolist() == ["bay"]
    assert found.enter_t[0] == pytest.approx(1.0) and found.exit_t[0] == pytest.approx(5.9)
    assert found.dwell_s[0] == pytest.approx(4.9) and not found.truncated[0]


def test_short_dropout_is_bridged_long_gap_splits():
    short = visits_of({1: path_of((IN, 20), (OUT, 15), (IN, 20))})  # 1.5 s outside: inside points 1.6 s apart
    assert len(short) == 1 and short.dwell_s[0] == pytest.approx(5.4)
    long = visits_of({1: path_of((IN, 20), (OUT, 40), (IN, 20))})  # 4 s outside
    assert len(long) == 2
    assert long.enter_t.tolist() == pytest.approx([0.0, 6.0]) and long.exit_t.tolist() == pytest.approx([1.9, 7.9])


def test_missing_points_count_as_a_gap():
    t_short = np.r_[np.arange(20) / 10, 3.5 + np.arange(20) / 10]  # not seen from 1.9 s to 3.5 s
    t_long = np.r_[np.arange(20) / 10, 9.0 + np.arange(20) / 10]
    path = path_of((IN, 40))
    assert len(visits_of({1: path}, times={1: t_short})) == 1
    assert len(visits_of({1: path}, times={1: t_long})) == 2


def test_still_inside_at_the_end_of_the_video_is_truncated_not_dropped():
    path = path_of((OUT, 5), (IN, 30))  # last point inside at 3.4 s
    found = visits_of({1: path}, video_end_s=3.5)
    assert len(found) == 1 and found.truncated.tolist() == [True]
    assert found.enter_t[0] == pytest.approx(0.5) and found.exit_t[0] == pytest.approx(3.4)
    # The track was lost inside long before the video ended: a normal visit.
    assert visits_of({1: path}, video_end_s=60.0).truncated.tolist() == [False]
    # The vehicle had left the zone before its track ended: not truncated either.
    assert visits_of({1: path_of((IN, 30), (OUT, 3))}, video_end_s=3.4).truncated.tolist() == [False]


def test_edge_counts_as_inside_and_only_dwell_polygons_count():
    edge = visits_of({1: path_of(((500.0, 250.0), 5))})
    assert len(edge) == 1
    origin_only = Polygon("approach", BAY.points, ("origin",))
    assert len(visits_of({1: path_of((IN, 5))}, polygons=[origin_only])) == 0


def test_several_tracks_and_polygons_sorted_by_enter_time():
    other = Polygon("kerb", ((600.0, 100.0), (1000.0, 100.0), (1000.0, 400.0), (600.0, 400.0)), ("dwell", "origin"))
    tracks = {1: path_of((IN, 10), (OUT, 10)), 2: path_of((OUT, 5), (IN, 5))}
    found = visits_of(tracks, polygons=[BAY, other])
    assert list(zip(found.track_id.tolist(), found.zone_id.tolist())) == [
        (1, "bay"),
        (2, "kerb"),
        (2, "bay"),
        (1, "kerb"),
    ]
    assert found.enter_t.tolist() == pytest.approx([0.0, 0.0, 0.5, 1.0])


def test_class_filter_per_polygon():
    buses = Polygon("bus_stop", BAY.points, ("dwell",), classes=("bus",))
    points = track_points({1: path_of((IN, 5)), 2: path_of((IN, 5))})
    found = zone_visits(points, {1: 1, 2: 0}, [buses], "bottom_center", 2.0, 100.0)
    assert found.track_id.tolist() == [1] and found.cls.tolist() == [1]


def test_no_points():
    assert len(zone_visits(TrackPoints.empty(), {}, [BAY], "bottom_center", 2.0, 10.0)) == 0


def test_zero_dropout_keeps_consecutive_samples_and_splits_at_the_first_sample_outside():
    assert len(visits_of({1: path_of((IN, 30))}, dropout_s=0.0)) == 1
    assert len(visits_of({1: path_of((IN, 10), (OUT, 1), (IN, 10))}, dropout_s=0.0)) == 2
    jittered = np.arange(30) / 10 + np.tile([0.0, 0.03], 15)  # uneven frame times
    assert len(visits_of({1: path_of((IN, 30))}, dropout_s=0.0, times={1: jittered})) == 1
