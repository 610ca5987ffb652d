"""SIGKILL at any point of a run loses nothing and doubles nothing: the next run finishes the job, and its
database equals an uninterrupted run's, table by table (``rel_support.RUN_SPECIFIC`` lists what may differ)."""

from __future__ import annotations

import hashlib
import random
import shutil
import signal
import time
from pathlib import Path

from rel_support import (
    assert_no_half_written_video,
    per_video_snapshot,
    processing_rows,
    query,
    run_cli,
    snapshot,
    start_cli,
    wait_for,
)

KILLS = 5
SEED = 20240101
NO_ROWS = hashlib.sha256(repr([]).encode()).hexdigest()
"""``rel_support`` checksum of an empty table."""


def _assert_done_videos_match(db: Path, reference: dict) -> None:
    """Every done video has exactly the rows the clean run gave it."""
    done = {row[0] for row in query(db, "SELECT video_id FROM videos WHERE status = 'done'")}
    stored = per_video_snapshot(db)
    for video_id in done:
        assert stored[video_id] == reference[video_id], f"video {video_id} differs from the clean run"


def _has_schema(db: Path) -> bool:
    return db.exists() and query(db, "SELECT count(*) FROM duckdb_tables() WHERE table_name = 'videos'")[0][0] > 0


def _done(db: Path) -> int:
    return query(db, "SELECT count(*) FROM videos WHERE status = 'done'")[0][0] if _has_schema(db) else 0


def _runs(db: Path) -> int:
    return query(db, "SELECT count(*) FROM runs")[0][0] if _has_schema(db) else 0


def _kill_point(rng: random.Random, db: Path, left: int):
    """A random moment of a run, as something it visibly does (not a delay, which a loaded machine stretches):
    its run recorded (before any claim), a video claimed (inside it), or 1..left-1 more videos stored (between
    them, with work still to do)."""
    runs, done = _runs(db), _done(db)
    kind = rng.choice(
        ["run recorded", "video claimed", "videos stored"] if left > 1 else ["run recorded", "video claimed"]
    )
    if kind == "run recorded":
        return kind, lambda: _runs(db) > runs
    if kind == "video claimed":
        return kind, lambda: processing_rows(db) > 0
    stored = rng.randrange(1, left)
    return f"{stored} videos stored", lambda: _done(db) >= done + stored


def test_sigkill_at_random_points_then_a_rerun_equals_a_clean_run(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    rng = random.Random(SEED)
    killed = []
    total = len(archive.clips())
    for _ in range(KILLS):
        left = total - _done(db)
        point, reached = _kill_point(rng, db, left)
        process = start_cli(archive.process_args(db))
        assert wait_for(lambda reached=reached, process=process: reached() or process.poll() is not None, timeout=120)
        if process.poll() is None:
            process.send_signal(signal.SIGKILL)
            killed.append(point)
        process.communicate()
        if _has_schema(db):
            assert_no_half_written_video(db)
            _assert_done_videos_match(db, clean.per_video)
    assert len(killed) >= KILLS - 1, f"only {killed} of {KILLS} runs were still going when the kill came"
    final = run_cli(archive.process_args(db))
    assert final.returncode == 0, final.stderr
    assert snapshot(db) == clean.snapshot
    assert query(db, "SELECT status FROM runs ORDER BY run_id DESC LIMIT 1") == [("ok",)]
    assert query(db, "SELECT count(*) FROM runs WHERE status = 'running'") == [(0,)]  # killed runs are closed


def test_sigkill_inside_a_video_is_cleaned_up_by_the_next_run(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    process = start_cli(archive.process_args(db))
    assert wait_for(lambda: processing_rows(db) > 0 or process.poll() is not None, timeout=60)
    process.send_signal(signal.SIGKILL)
    process.communicate()
    assert process.returncode == -signal.SIGKILL
    claimed = query(db, "SELECT video_id, run_id FROM videos WHERE status = 'processing'")
    assert len(claimed) == 1  # the kill came between the claim and the write
    assert_no_half_written_video(db)

    rerun = run_cli(archive.process_args(db))
    assert rerun.returncode == 0, rerun.stderr
    assert "cleaned up 1 video(s) left half-processed by a dead run" in rerun.stderr
    assert query(db, "SELECT status FROM runs WHERE run_id = ?", [claimed[0][1]]) == [("interrupted",)]
    assert snapshot(db) == clean.snapshot


def test_sigkill_during_a_reprocess_never_mixes_old_and_new_rows(archive, clean, tmp_path):
    """A changed config replaces each video's rows in one transaction: at every kill each video holds the old
    result, the new one, or nothing (failed, or claimed again after a failed claim); never parts of both."""
    job = tmp_path / "changed.toml"
    job.write_text("[tracker]\nn_init = 3\n")
    changed = run_cli(archive.process_args(tmp_path / "changed-clean.duckdb", "--job", str(job)))
    assert changed.returncode == 0, changed.stderr
    new_reference = per_video_snapshot(tmp_path / "changed-clean.duckdb")
    new_hash = dict(query(tmp_path / "changed-clean.duckdb", "SELECT video_id, config_hash FROM videos"))

    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    rng = random.Random(SEED + 1)
    for _ in range(2):
        process = start_cli(archive.process_args(db, "--job", str(job)))
        time.sleep(rng.uniform(clean.first_write_s, changed.wall_s))
        process.send_signal(signal.SIGKILL)
        process.communicate()
        stored = per_video_snapshot(db)
        for video_id, status, config_hash in query(db, "SELECT video_id, status, config_hash FROM videos"):
            nothing = dict.fromkeys(stored[video_id], NO_ROWS)
            if status == "failed":
                assert stored[video_id] == nothing, video_id
            elif status == "done" and config_hash == new_hash[video_id]:
                assert stored[video_id] == new_reference[video_id], video_id
            elif status == "done":
                assert stored[video_id] == clean.per_video[video_id], video_id
            else:  # claimed for the new config: the old rows, or none when an earlier kill's cleanup failed it
                assert stored[video_id] in (clean.per_video[video_id], nothing), video_id
    final = run_cli(archive.process_args(db, "--job", str(job)))
    assert final.returncode == 0, final.stderr
    assert snapshot(db) == snapshot(tmp_path / "changed-clean.duckdb")
