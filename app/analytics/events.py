"""All events of one video from its tracks and its camera's zones, and their rows for the database (SPEC 5, 6)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np
import pyarrow as pa

from app.columns import class_names
from app.analytics.crossings import LineCrossings, line_crossings
from app.analytics.dwell import ZoneVisits, zone_visits
from app.analytics.movements import Movements, movements
from app.analytics.zones import CameraZones
from app.config import AnalyticsConfig
from app.types import TrackPoints, TrackSummary


@dataclass(frozen=True)
class VideoEvents:
    """Line crossings, dwell-zone visits and turning movements of one video (times in seconds of the video)."""

    crossings: LineCrossings
    visits: ZoneVisits
    movements: Movements

    @classmethod
    def empty(cls) -> VideoEvents:
        return cls(LineCrossings.empty(), ZoneVisits.empty(), Movements.empty())

    def to_arrow(self, recorded_at: datetime, video_id: int) -> dict[str, pa.Table]:
        """Tables ``line_crossings``, ``zone_visits`` and ``movements`` with the columns of the database tables.

        recorded_at: the camera's wall clock at the video's first frame; ``*_ts`` columns are ``recorded_at`` plus
        the event's seconds, as ``timestamp('us')`` without a zone (an aware ``recorded_at`` keeps its wall-clock
        reading, as in the ``videos`` table). ``class`` holds names from :data:`app.CLASS_NAMES`, ``'unknown'``
        for ``-1``.
        """
        c, v, m = self.crossings, self.visits, self.movements
        return {
            "line_crossings": pa.table(
                {
                    "video_id": _video_ids(video_id, len(c)),
                    "track_id": pa.array(c.track_id, pa.int64()),
                    "line_id": pa.array(c.line_id.tolist(), pa.string()),
                    "direction": pa.array(c.direction.tolist(), pa.string()),
                    "frame": pa.array(c.frame, pa.int64()),
                    "ts": absolute_timestamps(recorded_at, c.t_seconds),
                    "class": class_names(c.cls),
                }
            ),
            "zone_visits": pa.table(
                {
                    "video_id": _video_ids(video_id, len(v)),
                    "track_id": pa.array(v.track_id, pa.int64()),
                    "zone_id": pa.array(v.zone_id.tolist(), pa.string()),
                    "enter_ts": absolute_timestamps(recorded_at, v.enter_t),
                    "exit_ts": absolute_timestamps(recorded_at, v.exit_t),
                    "dwell_s": pa.array(v.dwell_s, pa.float64()),
                    "truncated": pa.array(v.truncated, pa.bool_()),
                    "class": class_names(v.cls),
                }
            ),
            "movements": pa.table(
                {
                    "video_id": _video_ids(video_id, len(m)),
                    "track_id": pa.array(m.track_id, pa.int64()),
                    "from_zone": pa.array(m.from_zone.tolist(), pa.string()),
                    "to_zone": pa.array(m.to_zone.tolist(), pa.string()),
                    "start_ts": absolute_timestamps(recorded_at, m.start_t),
                    "end_ts": absolute_timestamps(recorded_at, m.end_t),
                    "class": class_names(m.cls),
                }
            ),
        }


def compute_events(
    points: TrackPoints,
    summary: TrackSummary,
    zones: CameraZones,
    config: AnalyticsConfig,
    video_end_s: float,
    frame_size: tuple[int, int] | None = None,
) -> VideoEvents:
    """Every event of one video.

    points: the video's track points; only tracks listed in ``summary`` (the confirmed, stored tracks) count.
    summary: gives each track's class (the confidence-weighted vote) for the zones' class filters and the events.
    zones: the camera's zones, rescaled to ``frame_size`` (width, height of the video) when that is given.
    video_end_s: seconds from the start to the end of the video (truncates visits still open then).
    """
    if frame_size is not None:
        zones = zones.rescaled(*frame_size)
    keep = np.isin(points.track_id, summary.track_id)
    if not keep.all():
        points = TrackPoints(
            points.track_id[keep], points.frame[keep], points.t_seconds[keep],
            points.xyxy[keep], points.conf[keep], points.cls[keep],
        )
    return VideoEvents(
        line_crossings(points, summary, zones.lines, zones.anchor, config.min_crossing_distance_px),
        zone_visits(points, summary, zones.polygons, zones.anchor, config.dwell_dropout_s, video_end_s),
        movements(points, summary, zones.polygons, zones.anchor),
    )


def absolute_timestamps(recorded_at: datetime, seconds: np.ndarray) -> pa.Array:
    """``recorded_at + seconds`` as a pyarrow ``timestamp('us')`` array, wall clock (an aware time drops its zone)."""
    base = np.datetime64(recorded_at.replace(tzinfo=None), "us")
    offsets = np.rint(np.asarray(seconds, np.float64) * 1e6).astype("timedelta64[us]")
    return pa.array(base + offsets, pa.timestamp("us"))


def _video_ids(video_id: int, n: int) -> pa.Array:
    return pa.array(np.full(n, video_id, np.int64), pa.int64())
