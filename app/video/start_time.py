"""Which camera recorded a video, and when the recording started (SPEC section 6, "Video start time").

The start comes from the first of these that has one:

1. ``filename``: ``InputConfig.camera_pattern`` searched on the file stem; its named group ``start`` is parsed
   with ``InputConfig.start_format`` (e.g. ``c010_20240305T064500.mp4``);
2. ``sidecar``: a JSON file beside the video, ``<video file name>.json`` (``clip.mp4.json``) or, failing that,
   ``<stem>.json`` (``clip.json``), holding ``{"camera": "c010", "recorded_at": "2024-03-05T06:45:00Z"}``
   (either key optional);
3. ``mtime``: the file's modification time.

The camera id comes from the pattern's ``camera`` group, else the sidecar's ``camera``, else
``InputConfig.default_camera``. All times are naive UTC: a time with an offset is converted to UTC, a time
without one (filename or sidecar) is taken as UTC already.

Example::

    video = video_origin(Path("c010_20240305T064500.mp4"), InputConfig())
    # Video(path=..., camera_id='c010', recorded_at=datetime(2024, 3, 5, 6, 45), start_source='filename', ...)
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal

from app.config import InputConfig
from app.errors import ConfigError, VideoError
from app.values import Video

StartSource = Literal["filename", "sidecar", "mtime"]


@dataclass(frozen=True)
class _Sidecar:
    camera: str | None
    recorded_at: datetime | None


def sidecar_path(video: Path) -> Path | None:
    """The sidecar JSON of ``video`` if one exists: ``clip.mp4.json`` first, then ``clip.json``."""
    for candidate in (video.with_name(video.name + ".json"), video.with_suffix(".json")):
        if candidate.is_file():
            return candidate
    return None


EARLIEST = datetime(1970, 1, 1)
LATEST = datetime(2100, 1, 1)
"""Recordings start and end in [EARLIEST, LATEST) (naive UTC): anything else is a typo or a broken clock, and
timestamps near year 9999 overflow what reports compute from them."""


def _to_naive_utc(moment: datetime) -> datetime:
    if moment.tzinfo is None:
        return moment
    try:
        return moment.astimezone(UTC).replace(tzinfo=None)
    except OverflowError:  # 9999-12-31T23:59:59-05:00 is in year 10000 in UTC: out of range like any other
        return datetime.max if moment.year > 1 else datetime.min


def check_recording_end(path: Path, start: datetime, duration_s: float) -> None:
    """Raise :class:`VideoError` when a recording from ``start`` (naive UTC, within range) lasting ``duration_s``
    seconds would end after :data:`LATEST` (a broken frame rate or frame count)."""
    if not duration_s < (LATEST - start).total_seconds():
        raise VideoError(f"{path}: a recording of {duration_s:.6g} s from {start.isoformat()} ends after {LATEST.year}")


def _read_sidecar(path: Path) -> _Sidecar:
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read sidecar: {exc.strerror or exc}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: sidecar is not valid JSON: {exc}") from exc
    except RecursionError:
        raise ConfigError(f"{path}: sidecar is not valid JSON: nested too deeply") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: sidecar must be a JSON object with 'camera' and/or 'recorded_at'")
    camera = data.get("camera")
    if camera is not None and (not isinstance(camera, str) or not camera.strip()):
        raise ConfigError(f"{path}: field 'camera' must be a non-empty string, got {str(camera)[:40]!r}")
    recorded_at = data.get("recorded_at")
    if recorded_at is not None:
        if not isinstance(recorded_at, str):
            raise ConfigError(f"{path}: field 'recorded_at' must be an ISO-8601 string, got {str(recorded_at)[:40]!r}")
        # Python 3.10's fromisoformat does not take a trailing 'Z' (UTC), which most tools write.
        text = recorded_at.strip()
        text = text[:-1] + "+00:00" if text[-1:] in ("Z", "z") else text
        try:
            start = _to_naive_utc(datetime.fromisoformat(text))
        except ValueError as exc:
            raise ConfigError(f"{path}: field 'recorded_at' is not an ISO-8601 time: {recorded_at[:40]!r}") from exc
    else:
        start = None
    return _Sidecar(camera.strip() if camera else None, start)


def _from_filename(path: Path, inputs: InputConfig) -> tuple[str | None, datetime | None]:
    try:
        pattern = re.compile(inputs.camera_pattern)
    except re.error as exc:
        raise ConfigError(f"input.camera_pattern: invalid regular expression {inputs.camera_pattern!r}: {exc}") from exc
    match = pattern.search(path.stem)
    if match is None:
        return None, None
    groups = match.groupdict()
    camera = groups.get("camera") or None
    start_text = groups.get("start")
    if not start_text:
        return camera, None
    try:
        start = datetime.strptime(start_text, inputs.start_format)
    except ValueError as exc:
        # The pattern matched, so the name is meant to carry a time: a mismatch is a configuration mistake,
        # and silently falling back to mtime would misdate every video of the run.
        raise ConfigError(
            f"{path}: start {start_text!r} from input.camera_pattern does not parse with "
            f"input.start_format {inputs.start_format!r}"
        ) from exc
    return camera, _to_naive_utc(start)


def video_origin(path: Path | str, inputs: InputConfig = InputConfig()) -> Video:
    """The video at ``path`` with its origin: ``camera_id``, ``recorded_at`` (naive UTC) and ``start_source``
    (``filename``, ``sidecar`` or ``mtime``), see the module docstring for the order.

    Raises :class:`ConfigError` for a bad sidecar or a start that does not parse with ``start_format`` (the
    message names the file and the field), :class:`VideoError` when the mtime is needed but the file is gone.
    """
    path = Path(path)
    camera, start = _from_filename(path, inputs)
    source: StartSource = "filename"
    if camera is None or start is None:
        sidecar_file = sidecar_path(path)
        sidecar = _read_sidecar(sidecar_file) if sidecar_file else _Sidecar(None, None)
        camera = camera or sidecar.camera
        if start is None and sidecar.recorded_at is not None:
            start, source = sidecar.recorded_at, "sidecar"
    if start is None:
        try:
            mtime = path.stat().st_mtime
        except OSError as exc:
            raise VideoError(f"{path}: cannot stat for its modification time: {exc.strerror or exc}") from exc
        try:
            start = datetime.fromtimestamp(mtime, tz=UTC).replace(tzinfo=None)
        except (OverflowError, OSError, ValueError):
            start = datetime.max
        source = "mtime"
    if not EARLIEST <= start < LATEST:
        where = {
            "filename": "file name",
            "sidecar": "sidecar's field 'recorded_at'",
            "mtime": "file's modification time",
        }[source]
        raise VideoError(
            f"{path}: recording start {start.isoformat()} from the {where} is not between {EARLIEST.year} and "
            f"{LATEST.year}"
        )
    return Video(path, camera_id=camera or inputs.default_camera, recorded_at=start, start_source=source)
