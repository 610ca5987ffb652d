"""Runs and the video manifest: ids, claiming, failing, cleaning up after dead processes."""

from __future__ import annotations

import json
from datetime import datetime, timedelta, timezone

import pytest
import sqlalchemy as sa
from store_builders import count, make_events, make_result, make_video

from app.store import Database, manifest, queries, results
from app.store.schema import runs, videos
from app.values import Video, video_id_for


def _video_row(db: Database, video_id: int) -> dict:
    with db.transaction() as c:
        return dict(c.execute(sa.select(videos).where(videos.c.video_id == video_id)).mappings().one())


def _owners_alive(pid: int, host: str) -> bool:
    return True


def test_video_id_is_deterministic_and_fits_bigint() -> None:
    sha = "f" * 64
    assert video_id_for(sha) == int("f" * 15, 16) < 2**63 - 1
    assert video_id_for("0123456789abcdef" + "0" * 48) == 0x0123456789ABCDE
    with pytest.raises(ValueError):
        video_id_for("abc")


def test_runs_are_numbered_and_finished(db: Database) -> None:
    first = db.run(manifest.begin_run, ["traffic-job", "process", "/videos"], '{"a": 1}', "0.1.0")
    second = db.run(manifest.begin_run, ["traffic-job", "process"], "{}", "0.1.0")
    assert second == first + 1
    db.run(manifest.finish_run, first, "failed", 3, 1, 2)
    with db.transaction() as c:
        row = c.execute(sa.select(runs).where(runs.c.run_id == first)).mappings().one()
    assert json.loads(row["argv"]) == ["traffic-job", "process", "/videos"]
    assert (row["status"], row["videos_ok"], row["videos_failed"], row["videos_skipped"]) == ("failed", 3, 1, 2)
    assert row["finished_at"] >= row["started_at"]
    summary = db.run(queries.status_summary)
    assert [r["run_id"] for r in summary["runs"]] == [second, first]
    assert summary["runs"][1]["status"] == "failed"


def test_lookup_follows_the_video_through_its_states(db: Database) -> None:
    video = make_video()
    run_id = db.run(manifest.begin_run, [], "{}", "0")
    assert db.run(manifest.lookup_video, video.sha256) is None
    assert db.run(manifest.claim_video, video, run_id, False, _owners_alive)[0] == "processing"
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "processing"
    summary, points = make_result(3, 4)
    db.run(results.write_video_result, video, summary, points, {}, run_id)
    found = db.run(manifest.lookup_video, video.sha256)
    assert (found["video_id"], found["status"], found["model_sha256"], found["config_hash"]) == (
        video.video_id,
        "done",
        "m1",
        "c1",
    )
    row = _video_row(db, video.video_id)
    assert row["owner_pid"] is None and row["error"] is None and row["run_id"] == run_id


def test_a_video_claimed_by_a_live_owner_cannot_be_claimed_again(db: Database) -> None:
    video = make_video()
    assert db.run(manifest.claim_video, video, 1, False, _owners_alive)[0] == "processing"
    assert db.run(manifest.claim_video, video, 1, False, _owners_alive)[0] == "processing"  # the same owner again
    other = Video(**{**video.__dict__, "owner_pid": 777})
    assert db.run(manifest.claim_video, other, 2, False, _owners_alive)[0] == "busy"
    assert _video_row(db, video.video_id)["owner_pid"] == 4242


def test_mark_failed_deletes_every_row_of_the_video(db: Database) -> None:
    video, other = make_video("a.mp4"), make_video("b.mp4")
    summary, points = make_result(5, 10)
    for v in (video, other):
        db.run(results.write_video_result, v, summary, points, make_events(), 1)
    db.run(manifest.mark_failed, video.video_id, "decode error at frame 7", 2)
    for table in ("tracks", "track_points", "line_crossings", "zone_visits", "movements"):
        assert count(db, f"SELECT count(*) FROM {table} WHERE video_id = :v", v=video.video_id) == 0, table
        assert count(db, f"SELECT count(*) FROM {table} WHERE video_id = :v", v=other.video_id) > 0, table
    row = _video_row(db, video.video_id)
    assert (row["status"], row["error"], row["run_id"]) == ("failed", "decode error at frame 7", 2)
    status = db.run(queries.status_summary)
    assert status["videos_by_status"] == {"done": 1, "processing": 0, "failed": 1}
    assert status["failed"][0]["path"] == str(video.path)


def test_mark_failed_new_records_a_video_never_claimed(db: Database) -> None:
    video = make_video()
    db.run(manifest.mark_failed_new, video, "no detections file", 1)
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "failed"
    assert count(db, "SELECT count(*) FROM cameras WHERE camera_id = 'c010'") == 1


def test_cleanup_stale_fails_videos_of_dead_owners_only(db: Database) -> None:
    dead, live, done = make_video("dead.mp4"), make_video("live.mp4", owner_pid=1), make_video("done.mp4")
    summary, points = make_result(2, 3)
    db.run(results.write_video_result, dead, summary, points, {}, 1)  # an earlier result, then a reprocess that died
    db.run(manifest.claim_video, dead, 2, True, _owners_alive)  # force: reprocess the done video
    db.run(manifest.claim_video, live, 2, True, _owners_alive)
    db.run(results.write_video_result, done, summary, points, {}, 2)
    calls = []

    def alive(pid: int, host: str) -> bool:
        calls.append((pid, host))
        return pid == 1

    assert db.run(manifest.cleanup_stale, alive) == [dead.video_id]
    assert sorted(calls) == [(1, "host-a"), (4242, "host-a")]
    assert db.run(manifest.lookup_video, dead.sha256)["status"] == "failed"
    assert "interrupted" in db.run(manifest.lookup_video, dead.sha256)["error"]
    assert count(db, "SELECT count(*) FROM track_points WHERE video_id = :v", v=dead.video_id) == 0
    assert db.run(manifest.lookup_video, live.sha256)["status"] == "processing"
    assert db.run(manifest.lookup_video, done.sha256)["status"] == "done"
    assert db.run(manifest.cleanup_stale, alive) == []


def test_record_helpers_and_time_zone_handling() -> None:
    probed = make_video(fps=25.0, frame_count=250, width=1280, height=720, fourcc="h264", frames_decoded=7)
    video = make_video(fps=0.0, frame_count=0, width=0, height=0).with_stream(probed)
    assert (video.fps, video.frame_count, video.width, video.height, video.fourcc, video.frames_decoded) == (
        25.0,
        250,
        1280,
        720,
        "h264",
        7,
    )
    aware = make_video(recorded_at=datetime(2024, 5, 6, 9, 0, tzinfo=timezone(timedelta(hours=2))))
    assert aware.recorded_at == datetime(2024, 5, 6, 7, 0)  # naive UTC, the store's convention
