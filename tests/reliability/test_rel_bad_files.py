"""Broken files among good ones: each fails alone, with a clear error stored in ``videos``, no rows, and exit
code 1; the good ones are stored as if the broken ones were not there."""

from __future__ import annotations

import json
import os
import random
import shutil
from pathlib import Path

import pytest
from rel_support import (
    Archive,
    assert_no_half_written_video,
    per_video_snapshot,
    query,
    run_cli,
    unprivileged,
)

from app.video.reader import probe

EXPECTED_ERRORS = {
    "zero.avi": "empty file (0 bytes)",
    "truncated.avi": "decoding stopped at frame",
    "flipped.avi": "decoding stopped at frame",
    "notvideo.mp4": "not a readable video (no known video container",
    "codec.avi": "codec 'ZZZZ' is not supported",
    "locked.avi": "cannot read: Permission denied",
}


def _flip_bytes(data: bytes, flips: int, seed: int) -> bytes:
    """``flips`` bytes inverted at seeded places of the middle third (headers and the index stay intact)."""
    rng = random.Random(seed)
    out = bytearray(data)
    for _ in range(flips):
        i = rng.randrange(len(data) // 3, 2 * len(data) // 3)
        out[i] ^= 0xFF
    return bytes(out)


def _broken_archive(archive: Archive, root: Path) -> tuple[Archive, list[Path]]:
    """Two good clips of ``archive`` and one file for every way a file can be broken, each with a det file."""
    broken = Archive(root)
    for folder in (broken.videos, broken.detections, broken.zones):
        folder.mkdir(parents=True)
    good = archive.clips()[:2]
    for clip in good:
        shutil.copy(clip, broken.videos / clip.name)
        shutil.copy(archive.detections / f"{clip.stem}.txt", broken.detections / f"{clip.stem}.txt")
    shutil.copy(archive.zones / "cam1.yaml", broken.zones / "cam1.yaml")
    data = good[0].read_bytes()
    contents = {
        "zero.avi": b"",
        "truncated.avi": data[: len(data) // 2],
        "flipped.avi": _flip_bytes(data, flips=200, seed=7),
        "notvideo.mp4": b"this is a shopping list, not a video\n" * 100,
        "codec.avi": data.replace(b"MJPG", b"ZZZZ"),  # a codec FFmpeg does not know, in a valid AVI
        "locked.avi": data[:-1] + bytes([data[-1] ^ 1]),  # a good clip with its own hash, made unreadable
    }
    for name, content in contents.items():
        (broken.videos / name).write_bytes(content)
        shutil.copy(archive.detections / f"{good[0].stem}.txt", broken.detections / f"{Path(name).stem}.txt")
    (broken.videos / "locked.avi").chmod(0)
    return broken, good


def test_each_broken_file_fails_alone_with_its_error_stored(archive, clean, tmp_path):
    try:
        privileges = unprivileged(tmp_path)
    except RuntimeError as exc:
        pytest.skip(f"running as root, where chmod 000 does not stop reading, and {exc}")
    broken, good = _broken_archive(archive, tmp_path / "archive")
    db = tmp_path / "traffic.duckdb"
    result = run_cli(broken.process_args(db, "--json"), **privileges)
    assert result.returncode == 1, result.stderr
    outcomes = {Path(v["video"]).name: v for v in json.loads(result.stdout)["videos"]}
    assert {name for name, v in outcomes.items() if v["status"] == "done"} == {clip.name for clip in good}
    stored = {
        Path(path).name: (status, error) for path, status, error in query(db, "SELECT path, status, error FROM videos")
    }
    for name, expected in EXPECTED_ERRORS.items():
        assert outcomes[name]["status"] == "failed", name
        assert expected in outcomes[name]["error"], (name, outcomes[name]["error"])
        status, error = stored[name]
        assert status == "failed" and expected in error and "\n" not in error, (name, error)
        assert str(broken.videos / name) in error  # the message names the file
    assert_no_half_written_video(db)
    per_video = per_video_snapshot(db)
    for (video_id,) in query(db, "SELECT video_id FROM videos WHERE status = 'done'"):
        assert per_video[video_id] == clean.per_video[video_id]  # as if the broken files were not there
    assert query(db, "SELECT status, videos_ok, videos_failed FROM runs") == [("failed", 2, len(EXPECTED_ERRORS))]


def test_keep_partial_keeps_what_decoded_and_the_default_drops_it_again(archive, tmp_path):
    broken = Archive(tmp_path / "archive")
    for folder in (broken.videos, broken.detections, broken.zones):
        folder.mkdir(parents=True)
    clip = archive.clips()[0]
    data = clip.read_bytes()
    (broken.videos / clip.name).write_bytes(data[: len(data) // 2])
    shutil.copy(archive.detections / f"{clip.stem}.txt", broken.detections)
    shutil.copy(archive.zones / "cam1.yaml", broken.zones)
    job = tmp_path / "partial.toml"
    job.write_text("[video]\nkeep_partial = true\n")
    db = tmp_path / "traffic.duckdb"

    kept = run_cli(broken.process_args(db, "--job", str(job)))
    assert kept.returncode == 0, kept.stderr
    [(status, decoded, frame_count)] = query(db, "SELECT status, frames_decoded, frame_count FROM videos")
    header = probe(broken.videos / clip.name).frame_count  # what the cut file's header still claims
    # stored as a video of the frames it holds, so its minutes of video (and `analyze`) are those it has
    assert status == "done" and 0 < decoded <= frame_count < header
    assert f"the file ends at frame {frame_count} of the {header} its header gives: kept as a" in kept.stdout
    assert query(db, "SELECT count(*) FROM track_points")[0][0] > 0
    events = query(db, "SELECT line_id, track_id, frame, direction FROM line_crossings ORDER BY ALL")
    again = run_cli(["analyze", "--db", str(db), "--zones", str(broken.zones), "--quiet"])
    assert again.returncode == 0, again.stderr
    assert query(db, "SELECT line_id, track_id, frame, direction FROM line_crossings ORDER BY ALL") == events

    # The default config differs (keep_partial is part of it): the video is redone, and now fails.
    dropped = run_cli(broken.process_args(db))
    assert dropped.returncode == 1
    assert query(db, "SELECT status FROM videos") == [("failed",)]
    assert query(db, "SELECT count(*) FROM track_points")[0][0] == 0


@pytest.mark.parametrize("keep_partial", [False, True], ids=["default", "keep_partial"])
def test_a_file_copied_again_complete_replaces_its_truncated_copy(archive, clean, tmp_path, keep_partial):
    """Last night's half-copied file and tonight's complete one share a path: only the complete one counts."""
    broken = Archive(tmp_path / "archive")
    for folder in (broken.videos, broken.detections, broken.zones):
        folder.mkdir(parents=True)
    clip = archive.clips()[0]
    data = clip.read_bytes()
    target = broken.videos / clip.name
    target.write_bytes(data[: len(data) // 2])
    shutil.copy(archive.detections / f"{clip.stem}.txt", broken.detections)
    shutil.copy(archive.zones / "cam1.yaml", broken.zones)
    job = tmp_path / "job.toml"
    job.write_text(f"[video]\nkeep_partial = {str(keep_partial).lower()}\n")
    db = tmp_path / "traffic.duckdb"
    first = run_cli(broken.process_args(db, "--job", str(job)))
    assert first.returncode == (0 if keep_partial else 1), first.stdout + first.stderr

    target.write_bytes(data)  # the copy completes
    second = run_cli(broken.process_args(db, "--job", str(job)))
    assert second.returncode == 0, second.stderr
    rows = query(db, "SELECT video_id, status FROM videos")
    assert len(rows) == 1 and rows[0][1] == "done"
    if not keep_partial:  # same config as the clean run: the very same rows
        assert per_video_snapshot(db)[rows[0][0]] == clean.per_video[rows[0][0]]
    tracks = query(db, "SELECT count(*), count(DISTINCT video_id) FROM tracks")[0]
    assert tracks[1] == 1  # the partial result is gone, not counted beside the complete one


def test_a_name_that_is_not_utf8_is_skipped_alone_and_the_others_processed(archive, clean, tmp_path):
    """A byte that is no UTF-8 in a file or folder name (Python sees a surrogate) cannot go in the database: that
    file is listed as skipped with the reason, and every other video is processed as in a clean run."""
    named = Archive(tmp_path / "archive")
    for folder in (named.videos, named.detections, named.zones):
        folder.mkdir(parents=True)
    clips = archive.clips()[:3]
    for clip in clips[:2]:
        shutil.copy(clip, named.videos / clip.name)
        shutil.copy(archive.detections / f"{clip.stem}.txt", named.detections / f"{clip.stem}.txt")
    bad_stem = os.fsdecode(b"cam1_\xff") + clips[2].stem[len("cam1") :]
    shutil.copy(clips[2], named.videos / f"{bad_stem}.avi")
    shutil.copy(archive.detections / f"{clips[2].stem}.txt", named.detections / f"{bad_stem}.txt")
    bad_folder = named.videos / os.fsdecode(b"night\xff")
    bad_folder.mkdir()
    shutil.copy(clips[2], bad_folder / clips[2].name)
    shutil.copy(archive.zones / "cam1.yaml", named.zones / "cam1.yaml")
    db = tmp_path / "traffic.duckdb"
    result = run_cli([*named.process_args(db, "--json"), str(bad_folder / clips[2].name)])
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    skipped = [line for line in result.stderr.splitlines() if line.startswith("skipped 2 path(s)")]
    assert len(skipped) == 1 and skipped[0].count("not valid UTF-8") == 2, result.stderr
    outcomes = {Path(v["video"]).name: v["status"] for v in json.loads(result.stdout)["videos"]}
    assert outcomes == {clip.name: "done" for clip in clips[:2]}
    per_video = per_video_snapshot(db)
    for (video_id,) in query(db, "SELECT video_id FROM videos"):
        assert per_video[video_id] == clean.per_video[video_id]
