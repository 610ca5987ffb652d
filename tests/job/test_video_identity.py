"""One content is one ``videos`` row: a second file with the same bytes is named as a copy and never takes the
stored one's counts, and a stored video whose name or sidecar now gives another camera or start is detected again
under them (its rows carry both), while a new mtime changes nothing."""

from __future__ import annotations

import json
import os
import shutil
from datetime import datetime

import duckdb
import pytest
from click.testing import CliRunner

from app.cli import main
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """One 6 s clip of camera cam1 (video, det file) and the camera file of cam1 and of cam2 (the same lines)."""
    root = tmp_path_factory.mktemp("identity")
    files = render_scene(SceneSpec(duration_s=6, seed=5, arrivals_per_min=90), root / "render", camera="cam1")
    dets = root / "dets.txt"
    noisy_detections(files.gt, dets, drop=0.0, jitter_px=1.0, seed=5)
    zones = root / "zones"
    zones.mkdir()
    text = files.zones.read_text()
    (zones / "cam1.yaml").write_text(text)
    (zones / "cam2.yaml").write_text(text.replace("camera: cam1", "camera: cam2"))
    return files.video, dets, zones


def _process(videos, dets, zones, db):
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return result.output


def _one_clip(clip, tmp_path, sidecar: dict):
    """Folders of one copy of the clip, ``clip.avi`` with ``sidecar`` beside it, and its det file; the zones and a
    database path."""
    video, det, zones = clip
    videos, dets = tmp_path / "videos", tmp_path / "dets"
    videos.mkdir(), dets.mkdir()
    shutil.copy(video, videos / "clip.avi")
    shutil.copy(det, dets / "clip.txt")
    (videos / "clip.avi.json").write_text(json.dumps(sidecar))
    return videos, dets, zones, tmp_path / "t.duckdb"


def _stored(db) -> tuple[list[tuple], list[tuple]]:
    with duckdb.connect(str(db), read_only=True) as con:
        videos = con.sql("SELECT regexp_extract(path, '[^/]+$'), camera_id, recorded_at FROM videos").fetchall()
        flows = con.sql(
            "SELECT camera_id, min(ts), count(*) FROM line_crossings JOIN videos USING (video_id) "
            "GROUP BY ALL ORDER BY ALL"
        ).fetchall()
    return sorted(videos), flows


def test_a_copy_under_another_name_is_named_and_never_takes_the_stored_counts(clip, tmp_path):
    video, det, zones = clip
    videos, dets = tmp_path / "videos", tmp_path / "dets"
    videos.mkdir(), dets.mkdir()
    for name in ("cam1_20260302T080000", "cam2_20260302T090000"):
        shutil.copy(video, videos / f"{name}.avi")
        shutil.copy(det, dets / f"{name}.txt")
    db = tmp_path / "t.duckdb"
    first = _process(videos, dets, zones, db)
    stored = _stored(db)
    assert stored[0] == [("cam1_20260302T080000.avi", "cam1", datetime(2026, 3, 2, 8))]
    assert [row[0] for row in stored[1]] == ["cam1"] and stored[1][0][2] > 0
    copy = videos / "cam2_20260302T090000.avi"
    said = (
        f"{copy}: the same content as {videos / 'cam1_20260302T080000.avi'}, stored for camera 'cam1' from 2026-03-02"
    )
    for output in (first, _process(videos, dets, zones, db)):  # the same run that stores it, and the next
        assert said in output, output
        assert _stored(db) == stored  # the copy never moves the stored counts to its camera and time
    status = CliRunner().invoke(main, ["db", "status", str(videos), "--db", str(db)])
    assert "pending     0" in status.output, status.output  # a run skips the copy: it is not waiting for one
    original = videos / "cam1_20260302T080000.avi"
    assert f"same file as a stored video: {copy} (stored as {original}, done)" in status.output
    (videos / "cam1_20260302T080000.avi").unlink()  # one of the two removed: the other is the video now
    _process(videos, dets, zones, db)
    videos_now, flows_now = _stored(db)
    assert videos_now == [("cam2_20260302T090000.avi", "cam2", datetime(2026, 3, 2, 9))]
    assert [(row[0], row[2]) for row in flows_now] == [("cam2", stored[1][0][2])]


def test_a_corrected_sidecar_detects_the_video_again_under_its_camera_and_start(clip, tmp_path):
    videos, dets, zones, db = _one_clip(clip, tmp_path, {"camera": "cam1", "recorded_at": "2026-03-02T08:00:00"})
    sidecar = videos / "clip.avi.json"
    _process(videos, dets, zones, db)
    ((_, first_ts, n),) = _stored(db)[1]

    sidecar.write_text(json.dumps({"camera": "cam2", "recorded_at": "2026-03-03T08:00:00"}))
    output = _process(videos, dets, zones, db)
    assert "stored for camera 'cam1' from 2026-03-02 08:00:00, now camera 'cam2' from 2026-03-03 08:00:00" in output
    assert "1 done" in output
    stored_videos, flows = _stored(db)
    assert stored_videos == [("clip.avi", "cam2", datetime(2026, 3, 3, 8))]
    assert flows == [("cam2", first_ts.replace(day=3), n)]  # the same vehicles, a day later, on cam2
    assert "1 skipped" in _process(videos, dets, zones, db)


def test_a_new_mtime_detects_nothing_again(clip, tmp_path):
    """A start taken from the file's mtime (the fallback) is not corrected by a copy that moved the mtime."""
    videos, dets, zones, db = _one_clip(clip, tmp_path, {"camera": "cam1"})
    _process(videos, dets, zones, db)
    stored = _stored(db)
    moved = (videos / "clip.avi").stat().st_mtime + 86_400
    os.utime(videos / "clip.avi", (moved, moved))
    output = _process(videos, dets, zones, db)
    assert "1 skipped" in output and "detected again" not in output, output
    assert _stored(db) == stored


def test_a_renamed_video_is_skipped_and_its_row_takes_the_new_path(clip, tmp_path):
    """Same content, same camera and start, the old name gone: nothing to detect, but the row names the file as it
    is now, so that `db status` no longer lists it as pending."""
    sidecar = {"camera": "cam1", "recorded_at": "2026-03-02T08:00:00"}
    videos, dets, zones, db = _one_clip(clip, tmp_path, sidecar)
    _process(videos, dets, zones, db)
    stored = _stored(db)
    for name in ("clip.avi", "clip.avi.json"):
        (videos / name).rename(videos / name.replace("clip", "renamed"))
    (dets / "clip.txt").rename(dets / "renamed.txt")
    output = _process(videos, dets, zones, db)
    assert "1 skipped" in output and "renamed or moved: its row names this path now" in output, output
    assert _stored(db) == ([("renamed.avi", "cam1", datetime(2026, 3, 2, 8))], stored[1])
    status = CliRunner().invoke(main, ["db", "status", str(videos), "--db", str(db)])
    assert "pending     0" in status.output, status.output


def test_a_failure_of_a_content_no_longer_at_its_path_is_forgotten_once_the_done_one_is_back(clip, tmp_path):
    """Last night's truncated copy failed; tonight the whole file is back and skipped as done: its failure is no
    longer that path's state, so `db status` stops listing it."""
    videos, dets, zones, db = _one_clip(clip, tmp_path, {"camera": "cam1", "recorded_at": "2026-03-02T08:00:00"})
    _process(videos, dets, zones, db)
    whole = (videos / "clip.avi").read_bytes()
    (videos / "clip.avi").write_bytes(whole[: len(whole) // 2])
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    assert CliRunner().invoke(main, args).exit_code == 1
    status = CliRunner().invoke(main, ["db", "status", "--db", str(db)])
    assert f"failed: {videos / 'clip.avi'}: " in status.output and "failed      1" in status.output, status.output
    (videos / "clip.avi").write_bytes(whole)
    assert "1 skipped" in _process(videos, dets, zones, db)
    status = CliRunner().invoke(main, ["db", "status", "--db", str(db)])
    assert f"failed: {videos / 'clip.avi'}" not in status.output and "failed      0" in status.output, status.output
