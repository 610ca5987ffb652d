"""compute_events on the example camera, and the store's Arrow tables of its events (SPEC 5)."""

from __future__ import annotations

from dataclasses import replace
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from app.analytics.events import VideoEvents, compute_events
from app.camera_file import load_zones
from app.common.columns import class_names
from app.config import AnalyticsConfig
from app.job.event_rows import event_tables
from app.store.arrow_tables import timestamps
from app.values import TrackPoints

from .helpers import line_path, summary, track_points

EXAMPLE = Path(__file__).resolve().parents[2] / "zones" / "example_c010.yaml"
START = datetime(2024, 5, 1, 6, 30, 0)


def scene() -> TrackPoints:
    """On the example camera (1920x1080): track 1 drives down across main_road and parks in car_park until the
    video ends at 8 s; track 2 drives up across main_road; track 3 is not in the summary (not confirmed)."""
    return track_points(
        {
            1: np.r_[line_path((1500, 400), (1500, 900), 30), np.tile([1500.0, 900.0], (50, 1))],
            2: line_path((600, 800), (600, 400), 30),
            3: line_path((700, 400), (700, 800), 30),
        }
    )


def events(points=None, zones=None, **kw) -> VideoEvents:
    points = scene() if points is None else points
    stored = summary(points, {1: 0, 2: -1}, only=[1, 2])
    return compute_events(points, stored, zones or load_zones(EXAMPLE), AnalyticsConfig(), 8.0, **kw)


def test_compute_events_on_the_example_camera():
    found = events()
    c = found.crossings
    # Track 2 has class -1 (unknown): the example line counts only the four vehicle classes.
    assert list(zip(c.track_id.tolist(), c.line_id.tolist(), c.direction.tolist())) == [(1, "main_road", "southbound")]
    v = found.visits
    assert v.zone_id.tolist() == ["car_park"] and v.truncated.tolist() == [True]
    assert v.exit_t[0] == pytest.approx(7.9)
    assert len(found.movements) == 0  # parked in the car park without leaving it


def test_only_tracks_in_the_summary_count():
    zones = load_zones(EXAMPLE)
    every_class = replace(zones, lines=(replace(zones.lines[0], classes=None),))
    c = events(zones=every_class).crossings
    assert list(zip(c.track_id.tolist(), c.direction.tolist(), c.cls.tolist())) == [
        (1, "southbound", 0),
        (2, "northbound", -1),
    ]  # track 3 crosses too, but is not a stored track


def test_zones_are_rescaled_to_the_video():
    small = track_points({1: line_path((750, 200), (750, 450), 30), 2: line_path((300, 400), (300, 200), 30)})
    found = events(small, frame_size=(960, 540))
    assert found.crossings.track_id.tolist() == [1] and found.crossings.direction.tolist() == ["southbound"]


def test_event_tables_match_the_database_columns():
    tables = event_tables(42, START, events())
    assert set(tables) == {"line_crossings", "zone_visits", "movements", "track_speeds"}
    crossings = tables["line_crossings"]
    assert crossings.schema == pa.schema(
        [
            ("video_id", pa.int64()),
            ("track_id", pa.int64()),
            ("line_id", pa.string()),
            ("direction", pa.string()),
            ("frame", pa.int64()),
            ("ts", pa.timestamp("us")),
            ("class", pa.string()),
            ("speed_kmh", pa.float64()),
            ("dropped_speed_kmh", pa.float64()),
        ]
    )
    row = crossings.to_pylist()[0]
    assert row["speed_kmh"] is None and tables["track_speeds"].num_rows == 0  # the camera is not calibrated
    assert row["dropped_speed_kmh"] is None
    assert row["video_id"] == 42 and row["class"] == "car" and row["direction"] == "southbound"
    t = events().crossings.t_seconds[0]
    assert row["ts"] == START + timedelta(microseconds=round(t * 1e6))
    visits = tables["zone_visits"]
    assert visits.column_names == [
        "video_id",
        "track_id",
        "zone_id",
        "enter_ts",
        "exit_ts",
        "dwell_s",
        "truncated",
        "class",
    ]
    assert visits.schema.field("truncated").type == pa.bool_()
    assert visits.to_pylist()[0]["exit_ts"] == START + timedelta(seconds=7.9)
    movements = tables["movements"]
    assert movements.column_names == ["video_id", "track_id", "from_zone", "to_zone", "start_ts", "end_ts", "class"]
    assert movements.num_rows == 0 and movements.schema.field("start_ts").type == pa.timestamp("us")


def test_empty_events_give_empty_tables():
    tables = event_tables(1, START, VideoEvents.empty())
    assert all(t.num_rows == 0 for t in tables.values())
    assert tables["zone_visits"].schema.field("dwell_s").type == pa.float64()


def test_class_names_and_timestamps():
    names = class_names(np.array([0, 1, 2, 3, -1, 9])).to_pylist()
    assert names == ["car", "bus", "truck", "van", "unknown", "unknown"]
    aware = datetime(2024, 5, 1, 8, 30, tzinfo=timezone(timedelta(hours=2)))
    # One rule for every timestamp of the store (as Video.recorded_at): an aware time is converted to UTC.
    assert timestamps(aware, np.array([1.5])).to_pylist() == [datetime(2024, 5, 1, 6, 30, 1, 500000)]
