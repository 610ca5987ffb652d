"""One video's events (:class:`app.analytics.events.VideoEvents`, numpy arrays) laid out as the rows of the store's
event tables: the step between analytics, which knows no table, and the store, which knows no stage.

Each event array becomes the column of the same meaning (``t_seconds`` -> ``ts``, ``enter_t`` -> ``enter_ts``, ...);
:func:`app.store.arrow_tables.event_table` then checks the columns against the schema, fills in ``video_id`` and
turns class ids and seconds into names and timestamps.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pyarrow as pa

from app.analytics.events import VideoEvents
from app.store.arrow_tables import event_table
from app.store.schema import EVENT_TABLES


def event_tables(video_id: int, recorded_at: datetime, events: VideoEvents) -> dict[str, pa.Table]:
    """The ``line_crossings``, ``zone_visits``, ``movements`` and ``track_speeds`` rows of one video's events, by
    table name (unknown speeds, NaN, become NULL).

    Each value is a column of the table (``video_id`` filled in, class ids and seconds converted by
    :func:`app.store.arrow_tables.event_table`), so the column set and order are the schema's
    (:data:`app.store.schema.EVENT_TABLES`).
    """
    c, v, m, s = events.crossings, events.visits, events.movements, events.speeds
    assert s is not None  # VideoEvents fills in empty speeds
    speed = np.asarray(events.crossing_speed_kmh, np.float64)
    dropped = np.asarray(events.dropped_speed_kmh, np.float64)
    columns = {
        "line_crossings": {
            "track_id": pa.array(np.asarray(c.track_id, np.int64)),
            "line_id": pa.array(c.line_id.tolist(), pa.string()),
            "direction": pa.array(c.direction.tolist(), pa.string()),
            "frame": pa.array(np.asarray(c.frame, np.int64)),
            "ts": pa.array(np.asarray(c.t_seconds, np.float64)),
            "class": pa.array(np.asarray(c.cls, np.int64)),
            "speed_kmh": pa.array(speed, pa.float64(), mask=np.isnan(speed)),
            "dropped_speed_kmh": pa.array(dropped, pa.float64(), mask=np.isnan(dropped)),
        },
        "zone_visits": {
            "track_id": pa.array(np.asarray(v.track_id, np.int64)),
            "zone_id": pa.array(v.zone_id.tolist(), pa.string()),
            "enter_ts": pa.array(np.asarray(v.enter_t, np.float64)),
            "exit_ts": pa.array(np.asarray(v.exit_t, np.float64)),
            "dwell_s": pa.array(np.asarray(v.dwell_s, np.float64)),
            "truncated": pa.array(np.asarray(v.truncated, bool)),
            "class": pa.array(np.asarray(v.cls, np.int64)),
        },
        "movements": {
            "track_id": pa.array(np.asarray(m.track_id, np.int64)),
            "from_zone": pa.array(m.from_zone.tolist(), pa.string()),
            "to_zone": pa.array(m.to_zone.tolist(), pa.string()),
            "start_ts": pa.array(np.asarray(m.start_t, np.float64)),
            "end_ts": pa.array(np.asarray(m.end_t, np.float64)),
            "class": pa.array(np.asarray(m.cls, np.int64)),
        },
        "track_speeds": {
            "track_id": pa.array(np.asarray(s.track_id, np.int64)),
            "class": pa.array(np.asarray(s.cls, np.int64)),
            "mean_speed_kmh": pa.array(np.asarray(s.mean_speed_kmh, np.float64)),
            "distance_m": pa.array(np.asarray(s.distance_m, np.float64)),
            "duration_s": pa.array(np.asarray(s.duration_s, np.float64)),
        },
    }
    return {
        name: event_table(EVENT_TABLES[name], video_id, recorded_at, pa.table(data)) for name, data in columns.items()
    }
