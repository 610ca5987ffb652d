"""video_origin: camera id and start time from the file name, else a sidecar, else the mtime."""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path

import pytest

from app.config import InputConfig
from app.errors import ConfigError
from app.values import Video
from app.video.start_time import video_origin

MTIME = datetime(2023, 11, 2, 21, 15, 30)
"""Naive UTC modification time given to every test video."""


def _video(folder: Path, name: str) -> Path:
    path = folder / name
    path.write_bytes(b"\x00" * 16)  # the content does not matter here
    stamp = MTIME.replace(tzinfo=UTC).timestamp()
    os.utime(path, (stamp, stamp))
    return path


def _origin(video: Video) -> tuple:
    """What video_origin tells about a video: (camera_id, recorded_at, start_source)."""
    return video.camera_id, video.recorded_at, video.start_source


def test_start_and_camera_from_the_file_name(tmp_path: Path) -> None:
    path = _video(tmp_path, "c010_20240305T064500.mp4")
    assert _origin(video_origin(path, InputConfig())) == ("c010", datetime(2024, 3, 5, 6, 45), "filename")


def test_the_file_name_wins_over_a_sidecar(tmp_path: Path) -> None:
    path = _video(tmp_path, "c010_20240305T064500.mp4")
    (tmp_path / "c010_20240305T064500.mp4.json").write_text(
        json.dumps({"camera": "other", "recorded_at": "2020-01-01T00:00:00"})
    )
    assert _origin(video_origin(path)) == ("c010", datetime(2024, 3, 5, 6, 45), "filename")


def test_sidecar_gives_camera_and_start_converted_to_naive_utc(tmp_path: Path) -> None:
    path = _video(tmp_path, "north gate.mp4")
    (tmp_path / "north gate.mp4.json").write_text(
        json.dumps({"camera": "north_gate", "recorded_at": "2024-03-05T07:45:00+01:00"})
    )
    assert _origin(video_origin(path)) == ("north_gate", datetime(2024, 3, 5, 6, 45), "sidecar")


def test_sidecar_named_after_the_stem_and_a_z_suffix(tmp_path: Path) -> None:
    path = _video(tmp_path, "clip.avi")
    (tmp_path / "clip.json").write_text(json.dumps({"recorded_at": "2024-03-05T06:45:00Z"}))
    assert _origin(video_origin(path, InputConfig(default_camera="cam_x"))) == (
        "cam_x",
        datetime(2024, 3, 5, 6, 45),
        "sidecar",
    )


def test_sidecar_with_only_a_camera_leaves_the_start_to_mtime(tmp_path: Path) -> None:
    path = _video(tmp_path, "clip.mp4")
    (tmp_path / "clip.mp4.json").write_text(json.dumps({"camera": "east"}))
    assert _origin(video_origin(path)) == ("east", MTIME, "mtime")


def test_mtime_in_utc_and_the_default_camera_when_nothing_else(tmp_path: Path) -> None:
    path = _video(tmp_path, "recording.mkv")
    assert _origin(video_origin(path, InputConfig(default_camera="yard"))) == ("yard", MTIME, "mtime")


def test_camera_from_the_name_and_start_from_the_sidecar(tmp_path: Path) -> None:
    inputs = InputConfig(camera_pattern=r"^(?P<camera>cam\d+)-")
    path = _video(tmp_path, "cam7-evening.mp4")
    (tmp_path / "cam7-evening.mp4.json").write_text(
        json.dumps({"camera": "ignored", "recorded_at": "2024-06-01T18:00:00"})
    )
    assert _origin(video_origin(path, inputs)) == ("cam7", datetime(2024, 6, 1, 18, 0), "sidecar")


def test_custom_pattern_and_format(tmp_path: Path) -> None:
    inputs = InputConfig(
        camera_pattern=r"(?P<start>\d{4}-\d{2}-\d{2}_\d{2}h\d{2})_(?P<camera>\w+)$", start_format="%Y-%m-%d_%Hh%M"
    )
    path = _video(tmp_path, "2024-03-05_06h45_bridge.mp4")
    assert _origin(video_origin(path, inputs)) == ("bridge", datetime(2024, 3, 5, 6, 45), "filename")


@pytest.mark.parametrize(
    ("content", "field"),
    [
        ('{"camera": "c1", "recorded_at": "yesterday"}', "'recorded_at'"),
        ('{"recorded_at": 1700000000}', "'recorded_at'"),
        ('{"camera": 12}', "'camera'"),
        ('{"camera": ""}', "'camera'"),
        ("[1, 2]", "JSON object"),
        ("{not json", "not valid JSON"),
    ],
)
def test_a_bad_sidecar_is_a_config_error_naming_file_and_field(tmp_path: Path, content: str, field: str) -> None:
    path = _video(tmp_path, "clip.mp4")
    sidecar = tmp_path / "clip.mp4.json"
    sidecar.write_text(content)
    with pytest.raises(ConfigError) as raised:
        video_origin(path)
    message = str(raised.value)
    assert message.startswith(str(sidecar))
    assert field in message
    assert "\n" not in message


def test_a_name_that_matches_but_does_not_parse_is_a_config_error(tmp_path: Path) -> None:
    path = _video(tmp_path, "c010_20241399T000000.mp4")  # month 13
    with pytest.raises(ConfigError, match=r"from input.camera_pattern does not parse with input.start_format"):
        video_origin(path)


def test_an_invalid_pattern_is_a_config_error(tmp_path: Path) -> None:
    path = _video(tmp_path, "clip.mp4")
    with pytest.raises(ConfigError, match=r"^input.camera_pattern: invalid regular expression"):
        video_origin(path, InputConfig(camera_pattern="(?P<camera>"))


def test_synthetic_clip_names_carry_camera_and_start(short_clip: Path) -> None:
    origin = video_origin(short_clip, InputConfig())
    assert _origin(origin) == ("synth", datetime(2024, 1, 1, 8, 0, 0), "filename")
