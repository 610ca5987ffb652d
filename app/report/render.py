"""Annotated video: a stored video redrawn with its tracks' boxes, ids and classes, its zones and live counts.

The video is found in the database by its path as recorded, else by its content hash (a file that moved). Each
source frame is written, so the output has the source's frame count and rate. Boxes come from ``track_points``;
when the video was processed at a lower sampling rate, a box is held until the next sampled frame. The panel counts,
per count line and direction, the ``line_crossings`` up to the current frame; it stands in the corner the vehicles'
paths cross least, and the arrows on the road carry the short tags ("1", "2") it spells out, so that neither hides
the traffic. A short trail of anchor points shows where each vehicle came from.

Example::

    render_video("videos/c010_20240506T070000.mp4", "traffic.duckdb", "annotated.mp4")
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.analytics.points import anchor_points
from app.analytics.zones import CameraZones
from app.camera_file import zones_from_rows
from app.common.files import file_sha256
from app.errors import ConfigError, DatabaseError, VideoError
from app.report.colors import class_bgr
from app.report.drawing import direction_tag, draw_box, draw_panel, draw_zones, image_scale, panel_size, quietest_corner
from app.report.source import open_database
from app.store import report_queries, results
from app.store.database import Database
from app.values import TrackPoints
from app.video.reader import probe, read_frames


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_video` wrote: the file, the frames written and the stored video it showed."""

    path: Path
    frames: int
    video_id: int
    tracks: int


def _find_video(db: Database, path: Path) -> dict:
    with db.transaction() as connection:
        for candidate in dict.fromkeys((str(path), str(path.resolve()))):
            video = report_queries.find_video(connection, path=candidate)
            if video is not None:
                return video
    with db.transaction() as connection:
        video = report_queries.find_video(connection, sha256=file_sha256(path))
    if video is None:
        raise DatabaseError(f"{path}: not in {db.path} (no stored video has its path or content); process it first")
    return video


class _FramePoints:
    """The track points to draw on each source frame, held over the frames skipped by sampling.

    points: one video's points sorted by (track_id, frame). hold: frames a point stays drawn after its own.
    """

    def __init__(self, points: TrackPoints, hold: int) -> None:
        self.points = points
        self.hold = hold
        order = np.argsort(points.frame, kind="stable")
        self.frames, first = np.unique(points.frame[order], return_index=True)
        self.groups = np.split(order, first[1:]) if len(order) else []

    def at(self, frame: int) -> np.ndarray:
        """Indices into ``points`` drawn at ``frame`` (those of the latest point frame within the hold)."""
        k = int(np.searchsorted(self.frames, frame, side="right")) - 1
        if k < 0 or frame - self.frames[k] > self.hold:
            return np.zeros(0, np.int64)
        return self.groups[k]


def _sampling_step(points: TrackPoints) -> int:
    """Frames between consecutive points of a track (the median), 1 for a video processed at its native rate."""
    same_track = points.track_id[1:] == points.track_id[:-1]
    steps = np.diff(points.frame)[same_track]
    return max(1, int(np.median(steps))) if len(steps) else 1


def _frame_row(index: int, t_seconds: float) -> str:
    return f"frame {index}  t={t_seconds:.1f}s"


def _panel(
    lines: list[str],
    directions: dict[str, list[str]],
    tagged: Mapping[str, tuple[str, ...]],
    counts: Mapping[tuple[str, str], int],
) -> list[str]:
    """Panel rows under the frame row: per line, each direction's tag (when its arrow is drawn), name and count."""

    def item(line: str, direction: str) -> str:
        tag = f"{direction_tag(tagged[line].index(direction))} " if direction in tagged.get(line, ()) else ""
        return f"{tag}{direction} {counts.get((line, direction), 0)}"

    return [f"{line}: " + "  ".join(item(line, d) for d in directions[line]) for line in lines]


def render_video(
    video_path: str | Path,
    db_path: str | Path | Database,
    out_mp4: str | Path,
    zones: CameraZones | None = None,
    trail_s: float = 2.0,
) -> RenderResult:
    """Write ``out_mp4`` (MPEG-4 Part 2, ``mp4v``): ``video_path`` annotated from what the database stored for it.

    zones: the camera's zones (any frame size; rescaled to the video), or None for the zones stored for the
    camera in the database (none drawn when there are none). trail_s: seconds of anchor trail behind each box.
    Raises :class:`VideoError` when the video cannot be read or the output cannot be written,
    :class:`DatabaseError` when the database does not know the video or its track points were pruned, and
    :class:`ConfigError` for ``zones`` of another camera than the video's.
    """
    path = Path(video_path)
    info = probe(path)
    db = open_database(db_path)
    video = _find_video(db, path)
    if video["points_pruned_at"] is not None:
        raise DatabaseError(
            f"{path}: its track points were deleted by `db prune` on {video['points_pruned_at']:%Y-%m-%d}, and a "
            "render draws them; its tracks, counts and reports are kept"
        )
    if zones is not None and zones.camera != video["camera_id"]:
        raise ConfigError(
            f"--zones: {zones.camera!r} is another camera's camera file; {path} is stored for camera "
            f"{video['camera_id']!r} (leave --zones out to draw the zones stored for it)"
        )
    video_id = int(video["video_id"])
    points = db.run(results.read_track_points, video_id)
    with db.transaction() as connection:
        crossings = report_queries.video_crossings(connection, video_id)
        classes = report_queries.video_track_classes(connection, video_id)
        if zones is None:
            camera_row, zone_rows = report_queries.camera_zones(connection, video["camera_id"])
            if camera_row and camera_row["width"] and camera_row["height"]:
                zones = zones_from_rows(video["camera_id"], (camera_row["width"], camera_row["height"]), zone_rows)
    if zones is not None:
        zones = zones.rescaled(info.width, info.height)
    anchor = zones.anchor if zones is not None else "bottom_center"
    anchors = anchor_points(points.xyxy, anchor)
    step = _sampling_step(points)
    per_frame = _FramePoints(points, hold=step - 1)
    trail_frames = max(1, int(round(trail_s * info.fps)))
    track_start = {int(t): int(i) for t, i in zip(*np.unique(points.track_id, return_index=True))}

    lines = [line.id for line in zones.lines] if zones is not None else []
    directions = {line.id: list(line.directions) for line in zones.lines} if zones is not None else {}
    for c in crossings:
        if c["line_id"] not in directions:
            lines.append(c["line_id"])
            directions[c["line_id"]] = []
        if c["direction"] not in directions[c["line_id"]]:
            directions[c["line_id"]].append(c["direction"])
    counts = {(line, d): 0 for line in lines for d in directions[line]}
    tagged = {line.id: line.directions for line in zones.lines} if zones is not None else {}
    final = Counter((c["line_id"], c["direction"]) for c in crossings)
    shape = (info.height, info.width)
    rows = [_frame_row(info.frame_count + 1, info.duration_s + 1.0), *_panel(lines, directions, tagged, final)]
    centres = (points.xyxy[:, :2] + points.xyxy[:, 2:]) / 2
    corner = quietest_corner(shape, panel_size(shape, rows), np.vstack([anchors, centres]))  # as wide as any frame's
    crossing_frames = np.array([c["frame"] if c["frame"] is not None else -1 for c in crossings], np.int64)

    out = Path(out_mp4)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Written beside it and moved in place once whole, so that an error or a Ctrl-C leaves neither a cut video
    # under the name asked for nor a half file beside it, and a file already there stays as it was.
    partial = out.with_name(f".{out.stem}.partial{out.suffix}")
    writer = cv2.VideoWriter(str(partial), cv2.VideoWriter.fourcc(*"mp4v"), info.fps, (info.width, info.height))
    if not writer.isOpened():
        raise VideoError(f"{out}: cannot write an mp4v video there")
    written, next_crossing = 0, 0
    whole = False
    try:
        for frame in read_frames(path, keep_partial=True):
            image = frame.image
            if zones is not None:
                draw_zones(image, zones, alpha=0.2, tags=True)
            while next_crossing < len(crossings) and crossing_frames[next_crossing] <= frame.index:
                c = crossings[next_crossing]
                counts[(c["line_id"], c["direction"])] += 1
                next_crossing += 1
            thickness = max(1, int(round(image_scale(image))))
            for i in per_frame.at(frame.index):
                track = int(points.track_id[i])
                name = classes.get(track, "unknown")
                color = class_bgr(name)
                first = track_start[track]
                j = first + int(np.searchsorted(points.frame[first : i + 1], points.frame[i] - trail_frames))
                trail = np.round(anchors[j : i + 1]).astype(np.int32)
                cv2.polylines(image, [trail], False, color, thickness, cv2.LINE_AA)
                draw_box(image, points.xyxy[i], f"#{track} {name}", color)
            draw_panel(
                image,
                [_frame_row(frame.index, frame.t_seconds), *_panel(lines, directions, tagged, counts)],
                corner=corner,
            )
            writer.write(image)
            written += 1
        whole = True
    finally:
        writer.release()
        if whole:
            partial.replace(out)
        else:
            partial.unlink(missing_ok=True)
    return RenderResult(out, written, video_id, len(track_start))
