"""All events of one video from its tracks and its camera's zones (SPEC 6); :mod:`app.job.event_rows` lays out
their rows."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from app.analytics.crossings import LineCrossings, line_crossings
from app.analytics.dwell import ZoneVisits, zone_visits
from app.analytics.movements import Movements, movements
from app.analytics.speeds import TrackSpeeds, crossing_speeds, speed_series, track_speeds
from app.analytics.zones import CameraZones
from app.config import AnalyticsConfig
from app.values import TrackPoints, TrackSummary

_NOT_GIVEN = np.zeros(0)
"""The default of the speed arrays of :class:`VideoEvents`, replaced by one NaN per crossing (an identity marker)."""


@dataclass(frozen=True)
class VideoEvents:
    """Line crossings, dwell-zone visits, turning movements and speeds of one video (times in seconds of the video).

    crossing_speed_kmh: (C,) float64 speed of each crossing of ``crossings`` (NaN when unknown, all NaN for a
    camera without calibration). speeds: the mean speed of each track with a known one (empty without
    calibration). dropped_speed_kmh: (C,) float64 the measured speed of a crossing whose ``crossing_speed_kmh``
    is NaN because it exceeded ``AnalyticsConfig.max_speed_kmh``, NaN for every other crossing.
    """

    crossings: LineCrossings
    visits: ZoneVisits
    movements: Movements
    crossing_speed_kmh: np.ndarray = field(default_factory=lambda: _NOT_GIVEN)
    speeds: TrackSpeeds = field(default_factory=TrackSpeeds.empty)
    dropped_speed_kmh: np.ndarray = field(default_factory=lambda: _NOT_GIVEN)

    def __post_init__(self) -> None:
        if self.crossing_speed_kmh is _NOT_GIVEN:
            object.__setattr__(self, "crossing_speed_kmh", np.full(len(self.crossings), np.nan))
        if self.dropped_speed_kmh is _NOT_GIVEN:
            object.__setattr__(self, "dropped_speed_kmh", np.full(len(self.crossings), np.nan))
        if len(self.crossing_speed_kmh) != len(self.crossings):
            raise ValueError(f"{len(self.crossing_speed_kmh)} crossing speeds for {len(self.crossings)} crossings")
        if len(self.dropped_speed_kmh) != len(self.crossings):
            raise ValueError(f"{len(self.dropped_speed_kmh)} dropped speeds for {len(self.crossings)} crossings")

    @classmethod
    def empty(cls) -> VideoEvents:
        return cls(LineCrossings.empty(), ZoneVisits.empty(), Movements.empty())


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
    zones: the camera's zones, rescaled to ``frame_size`` (width, height of the video) when that is given (else
    the video is taken to have the camera file's ``frame_size``); a calibrated camera also gets speeds, those over
    ``config.max_speed_kmh`` dropped (see :class:`VideoEvents`).
    video_end_s: seconds from the start to the end of the video (truncates visits still open then).
    """
    if frame_size is not None:
        zones = zones.rescaled(*frame_size)
    keep = np.isin(points.track_id, summary.track_id)
    if not keep.all():
        points = points.select(keep)
    crossings = line_crossings(
        points, summary, zones.lines, zones.anchor, config.min_crossing_distance_px, config.entry_lookback_s
    )
    visits = zone_visits(points, summary, zones.polygons, zones.anchor, config.dwell_dropout_s, video_end_s)
    moves = movements(
        points, summary, zones.polygons, zones.anchor, config.entry_lookback_s, config.min_crossing_distance_px
    )
    if zones.calibration is None:
        return VideoEvents(crossings, visits, moves)
    series = speed_series(points, zones.calibration, zones.frame_size, zones.anchor, config.speed_window_s)
    measured = crossing_speeds(crossings, points, series)
    impossible = measured > config.max_speed_kmh  # NaN compares False
    per_track = track_speeds(points, series, summary)
    plausible = per_track.mean_speed_kmh <= config.max_speed_kmh
    per_track = TrackSpeeds(**{f.name: getattr(per_track, f.name)[plausible] for f in fields(TrackSpeeds)})
    return VideoEvents(
        crossings,
        visits,
        moves,
        np.where(impossible, np.nan, measured),
        per_track,
        np.where(impossible, measured, np.nan),
    )
