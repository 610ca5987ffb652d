"""The manifest's claim protocol in-process: skip, busy, claim, release, supersede (the CLI tests drive it
through real processes; these pin each decision down)."""

from __future__ import annotations

import hashlib
import socket
from datetime import datetime

import numpy as np
import pytest
from click.testing import CliRunner

from app.cli import main
from app.store import Database, manifest, results
from app.values import TrackPoints, TrackSummary, Video, video_id_for


def _video(content: str, path: str = "/videos/c1_20240101T000000.mp4", **fields) -> Video:
    sha = hashlib.sha256(content.encode()).hexdigest()
    values = dict(
        video_id=video_id_for(sha),
        camera_id="c1",
        path=path,
        sha256=sha,
        size_bytes=10,
        recorded_at=datetime(2024, 1, 1),
        start_source="filename",
        model_sha256="m",
        config_hash="c",
        owner_pid=100,
        owner_host="here",
    )
    values.update(fields)
    return Video(**values)


def _result(n: int) -> tuple[TrackSummary, TrackPoints]:
    points = TrackPoints(
        track_id=np.ones(n, np.int64),
        frame=np.arange(n),
        t_seconds=np.arange(n) / 10.0,
        xyxy=np.tile(np.float32([1, 2, 3, 4]), (n, 1)),
        conf=np.full(n, 0.9, np.float32),
        cls=np.zeros(n, np.int64),
    )
    return TrackSummary.from_points(points), points


def _rows(db: Database, video: Video) -> int:
    with db.transaction() as c:
        return c.exec_driver_sql("SELECT count(*) FROM track_points WHERE video_id = ?", (video.video_id,)).scalar()


@pytest.fixture
def db(tmp_path) -> Database:
    database = Database(tmp_path / "t.duckdb")
    database.ensure_schema()
    return database


def never_alive(pid: int, host: str) -> bool:
    return False


def always_alive(pid: int, host: str) -> bool:
    return True


def test_done_with_same_model_and_config_is_skipped_and_a_change_is_claimed(db):
    video = _video("a")
    assert db.run(manifest.claim_video, video, 1, False, always_alive)[0] == "processing"
    db.run(results.write_video_result, video, *_result(5), {}, 1)
    assert db.run(manifest.claim_video, video, 2, False, always_alive)[0] == "skipped"
    assert db.run(manifest.claim_video, video, 2, True, always_alive)[0] == "processing"  # --force
    changed = Video(**{**video.__dict__, "config_hash": "c2"})
    db.run(results.write_video_result, video, *_result(5), {}, 1)
    claim = db.run(manifest.claim_video, changed, 3, False, always_alive)
    assert claim[0] == "processing" and claim[1]["config_hash"] == "c"
    assert _rows(db, video) == 5  # the old result stays until the new one replaces it


def test_another_live_owner_makes_it_busy_and_a_dead_one_is_taken_over(db):
    video = _video("a")
    db.run(manifest.claim_video, video, 1, False, always_alive)
    other = Video(**{**video.__dict__, "owner_pid": 200})
    assert db.run(manifest.claim_video, other, 2, False, always_alive)[0] == "busy"
    assert db.run(manifest.claim_video, other, 2, False, never_alive)[0] == "processing"
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "processing"


def test_release_puts_a_done_row_back_and_fails_a_new_one(db):
    done, new = _video("a"), _video("b", path="/videos/other.mp4")
    db.run(results.write_video_result, done, *_result(4), {}, 1)
    claim = db.run(manifest.claim_video, Video(**{**done.__dict__, "config_hash": "c2"}), 2, False, always_alive)
    assert db.run(manifest.release_video, done, claim[1], "interrupted", 2)
    restored = db.run(manifest.lookup_video, done.sha256)
    assert (restored["status"], restored["config_hash"]) == ("done", "c") and _rows(db, done) == 4
    claim = db.run(manifest.claim_video, new, 2, False, always_alive)
    assert db.run(manifest.release_video, new, claim[1], "interrupted: SIGTERM", 2)
    assert db.run(manifest.lookup_video, new.sha256)["status"] == "failed"
    assert not db.run(manifest.release_video, new, None, "twice", 2)  # not claimed any more: nothing to undo


def test_a_run_whose_claim_was_taken_over_fails_nothing(db):
    """Two ``--force`` runs of one archive: B takes over A's claim (a live one: --force does), and A, whose result
    shard B then replaced or landed, must not fail the video and delete the rows (a stored video was lost so)."""
    video = _video("a")
    db.run(results.write_video_result, video, *_result(4), {}, 1)
    db.run(manifest.claim_video, video, 2, True, always_alive)  # run 2, --force
    other = Video(**{**video.__dict__, "owner_pid": 200})
    db.run(manifest.claim_video, other, 3, True, always_alive)  # run 3, --force, takes it over
    state = db.run(manifest.fail_claim, video.video_id, "its result shard vanished from staging", 2)
    assert (state["status"], state["run_id"]) == ("processing", 3)
    assert _rows(db, video) == 4  # the previous result, still there for run 3 to replace
    db.run(results.write_video_result, other, *_result(5), {}, 3)
    assert db.run(manifest.fail_claim, video.video_id, "unusable shard", 2)["status"] == "done"
    assert _rows(db, video) == 5
    claim = db.run(manifest.claim_video, video, 4, True, always_alive)  # a claim still its own fails as before
    assert claim[0] == "processing" and db.run(manifest.fail_claim, video.video_id, "broken", 4) is None
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "failed" and _rows(db, video) == 0


def test_release_after_the_write_changes_nothing(db):
    video = _video("a")
    claim = db.run(manifest.claim_video, video, 1, False, always_alive)
    db.run(results.write_video_result, video, *_result(3), {}, 1)
    assert not db.run(manifest.release_video, video, claim[1], "interrupted", 1)
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "done" and _rows(db, video) == 3


def test_new_contents_of_a_path_supersede_the_old(db):
    truncated, complete = _video("half"), _video("whole")
    db.run(results.write_video_result, truncated, *_result(2), {}, 1)  # kept partially (keep_partial)
    db.run(manifest.claim_video, complete, 2, False, always_alive)
    assert _rows(db, truncated) == 2  # still there while the new contents are processed
    db.run(results.write_video_result, complete, *_result(6), {}, 2)
    assert db.run(manifest.lookup_video, truncated.sha256) is None and _rows(db, truncated) == 0
    failed = _video("broken")
    db.run(manifest.mark_failed_new, failed, "decoding stopped", 3)
    db.run(manifest.claim_video, complete, 4, True, always_alive)
    assert db.run(manifest.lookup_video, failed.sha256) is None  # a failure of older contents is dropped at the claim


def test_db_status_says_which_runs_and_claims_a_dead_process_left(db):
    """A run killed with -9 stays ``running`` and its video ``processing`` until the next run cleans up: the
    status says their process is gone instead of reading as a run going on, and prints no ``None`` counts."""
    host = socket.gethostname()
    dead = 4_194_000  # above any pid this machine hands out (pid_max is at most 4,194,304)
    run_id = db.run(manifest.begin_run, ["process"], "{}", "test", (dead, host, None))
    video = _video("a", owner_pid=dead, owner_host=host)
    db.run(manifest.claim_video, video, run_id, False, always_alive)
    result = CliRunner().invoke(main, ["db", "status", "--db", str(db.path)])
    assert result.exit_code == 0, result.output
    assert f"pid {dead} on {host} (run {run_id}) (its process is gone: the next run takes it over)" in result.output
    assert "running (its process is gone: the next run closes it): - ok, - failed, - skipped" in result.output
    assert "None" not in result.output
