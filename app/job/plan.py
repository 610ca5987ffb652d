"""Discovery and planning: which video files a run handles, and each one's camera, start time and zones; then
the identity a video is claimed under (:func:`identified`).

Nothing here opens the database or a video's frames; a bad camera file stops the run (ConfigError) before
anything is written, a bad file name or sidecar makes only its video fail.
"""

from __future__ import annotations

import errno
import fnmatch
import hashlib
import os
import socket
from collections.abc import Callable, Iterable
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

from app.analytics.zones import CameraZones
from app.camera_file import find_camera_zones
from app.config import JobConfig, camera_id_problem
from app.errors import ConfigError, VideoError
from app.job.lifecycle import VideoOutcome
from app.values import Video, VideoStatus, video_id_for
from app.video.start_time import video_origin


def discover_videos(
    paths: Iterable[Path],
    patterns: tuple[str, ...],
    recursive: bool,
    on_skip: Callable[[Path, str], None] | None = None,
) -> list[Path]:
    """Video files named on the command line, and those matching ``patterns`` under named folders.

    A file named on the command line must match one of ``patterns`` too (by its name, in any case): ``process
    videos/*`` would otherwise take the det files and notes beside the videos, and a decoder that opens a text
    file as a stream of frames stores it as a video, its made-up tracks counted with the camera's.

    Paths are kept as found (absolute, links not resolved), because a link's own name carries the camera and
    start time (``c010_20261212T060000.mp4 -> clip.mp4``). What matches a pattern but is no file to read (a
    dangling link, a link loop, a folder named ``x.mp4``), and a path that is not valid UTF-8 (the database stores
    paths as text), is left out and reported to ``on_skip(path, reason)``.
    """
    found: list[Path] = []
    for path in paths:
        path = Path(path)
        if path.is_dir():
            for pattern in patterns:
                found.extend(path.rglob(pattern) if recursive else path.glob(pattern))
        elif path.exists():
            if path.is_file() and not any(
                fnmatch.fnmatch(path.name.lower(), p.rsplit("/", 1)[-1].lower()) for p in patterns
            ):
                if on_skip is not None:
                    on_skip(path, f"its name matches none of input.patterns ({', '.join(patterns)}); if it is a "
                            "video, add its pattern there or give --pattern")  # fmt: skip
                continue
            found.append(path)
        elif path.is_symlink():
            found.append(path)  # named on the command line: reported below as dangling
        else:
            raise ConfigError(f"{path}: no such file or folder")
    videos = []
    for path in sorted({Path(os.path.abspath(p)) for p in found}):
        reason = _not_a_file(path)
        if reason is None:
            videos.append(path)
        elif on_skip is not None:
            on_skip(path, reason)
    return videos


def _not_a_file(path: Path) -> str | None:
    """Why ``path`` is no video file to read, or None when it is one."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        return "its name is not valid UTF-8, which the database cannot store: rename it"
    try:
        if path.is_file():
            return None
    except OSError as exc:  # a link loop, on some Pythons
        return f"cannot be followed ({exc.strerror or exc})"
    if path.is_symlink():
        try:
            path.resolve(strict=True)
        except RuntimeError:
            return "symbolic link loop"
        except OSError as exc:
            return (
                "symbolic link loop" if exc.errno == errno.ELOOP else f"dangling symbolic link to {os.readlink(path)}"
            )
    if path.is_dir():
        return "a folder, not a video file"
    return "not a regular file"


Planned = Video | VideoOutcome
"""A discovered video with its origin (camera, start), or the ``FAILED`` outcome it has before it is opened."""


def planned_video(item: Planned) -> Video:
    return item.video if isinstance(item, VideoOutcome) else item


def distinct_files(planned: list[Planned]) -> tuple[list[Planned], list[tuple[Planned, Path]]]:
    """Planned videos with one path per file: of the paths that lead to the same file (a link and its target),
    the one whose name gives the start time is kept, else the first. Returns (kept, [(dropped, kept path)])."""
    targets = [planned_video(item).path.resolve() for item in planned]
    chosen: dict[Path, Planned] = {}
    for item, target in zip(planned, targets):
        held = chosen.get(target)
        if held is None or (_named(item) and not _named(held)):
            chosen[target] = item
    kept = [item for item, target in zip(planned, targets) if chosen[target] is item]
    dropped = [
        (item, planned_video(chosen[target]).path)
        for item, target in zip(planned, targets)
        if chosen[target] is not item
    ]
    return kept, dropped


def _named(item: Planned) -> bool:
    return isinstance(item, Video) and item.start_source == "filename"


def plan_videos(config: JobConfig, videos: list[Path]) -> tuple[list[Planned], dict[str, CameraZones | None]]:
    """Camera and start time of every video, and the zones of every camera, before anything is written.

    A bad camera file is the job's configuration: it raises ConfigError, so the run stops before touching the
    database. A bad sidecar or file name belongs to one video, which then fails alone.
    """
    zones_of: dict[str, CameraZones | None] = {}
    planned: list[Planned] = []
    for path in videos:
        try:
            video = video_origin(path, config.inputs)
        except (ConfigError, VideoError) as exc:
            planned.append(VideoOutcome(Video(path), VideoStatus.FAILED, error=str(exc)))
            continue
        if camera_id_problem(video.camera_id):
            problem = f"{path}: camera {video.camera_id[:60]!r} {camera_id_problem(video.camera_id)}"
            planned.append(VideoOutcome(Video(path), VideoStatus.FAILED, error=problem))
            continue
        if video.camera_id not in zones_of:
            zones_of[video.camera_id] = (
                find_camera_zones(config.zones_dir, video.camera_id) if config.zones_dir else None
            )
        planned.append(video)
    return planned, zones_of


def path_key(path: Path) -> str:
    """Stand-in for the content hash of a file that cannot be read, stable across runs for the same path."""
    return hashlib.sha256(b"unreadable file at " + str(path).encode()).hexdigest()


def identified(
    video: Video,
    sha256: str,
    config_hash: str = "",
    model_sha256: str = "",
    analytics_hash: str = "",
    default_camera: str = "default",
) -> Video:
    """``video`` with its identity (content hash, size), the hashes its rows depend on, and this process as its
    owner: what its ``videos`` row records. A video without an origin (it failed early) gets ``default_camera``,
    its modification time as start, and ``unknown`` as start source."""
    try:
        stat = video.path.stat()
        size, mtime = stat.st_size, stat.st_mtime
    except OSError:
        size, mtime = None, 0.0
    if video.recorded_at is None:
        recorded_at = datetime.fromtimestamp(mtime, tz=UTC).replace(tzinfo=None)
        video = replace(video, camera_id=default_camera, recorded_at=recorded_at, start_source="unknown")
    return replace(
        video,
        video_id=video_id_for(sha256),
        sha256=sha256,
        size_bytes=size,
        model_sha256=model_sha256,
        config_hash=config_hash,
        analytics_hash=analytics_hash,
        owner_pid=os.getpid(),
        owner_host=socket.gethostname(),
    )
