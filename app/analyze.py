"""``traffic-job analyze``: recompute every video's events from its stored tracks, after a zone change.

Detection and tracking are not rerun: the stored track points and track classes are read back, the camera's
current zones are applied, and each video's event rows are replaced in one transaction (its tracks are kept).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from app.analytics.events import compute_events
from app.analytics.zones import find_camera_zones, zones_hash
from app.config import AnalyticsConfig
from app.store.database import Database


@dataclass(frozen=True)
class AnalyzedVideo:
    video_id: int
    camera_id: str
    path: str
    crossings: int
    visits: int
    movements: int
    """-1 in each count when the camera has no zones file (its events were cleared)."""


def analyze_stored(
    database: Path,
    zones_dir: Path,
    config: AnalyticsConfig,
    camera: str | None = None,
    progress: bool = True,
) -> list[AnalyzedVideo]:
    """Replace the events of every done video (of ``camera``, or all) with those of the current zones."""
    db = Database(database)
    db.ensure_schema()
    videos = db.done_videos(camera)
    zones_by_camera = {}
    done: list[AnalyzedVideo] = []
    for video in tqdm(videos, desc="analyze", unit="video", disable=not progress):
        camera_id = video["camera_id"]
        if camera_id not in zones_by_camera:
            zones = find_camera_zones(zones_dir, camera_id)
            zones_by_camera[camera_id] = zones
            if zones is not None:
                db.upsert_camera(
                    camera_id, video["width"], video["height"], zones_hash(zones), zones.to_rows(), name=zones.name
                )
        zones = zones_by_camera[camera_id]
        video_id = video["video_id"]
        if zones is None:
            db.write_events(video_id, {})
            done.append(AnalyzedVideo(video_id, camera_id, video["path"], -1, -1, -1))
            continue
        events = compute_events(
            db.read_track_points(video_id),
            db.read_track_summary(video_id),
            zones,
            config,
            video["frame_count"] / video["fps"],
            frame_size=(video["width"], video["height"]),
        )
        db.write_events(video_id, events.to_arrow(video["recorded_at"], video_id))
        done.append(
            AnalyzedVideo(
                video_id, camera_id, video["path"], len(events.crossings), len(events.visits), len(events.movements)
            )
        )
    return done
