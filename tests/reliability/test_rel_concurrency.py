"""Two runs on one database file at once, and readers during a run.

DuckDB lets one process at a time open a file (read-write, or any number read-only). The store never keeps
the file open between transactions, so processes take turns transaction by transaction, waiting up to
``output.lock_timeout_s`` for each other; claims in ``videos`` make each video processed by one run only.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from collections import Counter
from dataclasses import replace

import duckdb
from rel_support import (
    PER_VIDEO_TABLES,
    assert_no_half_written_video,
    query,
    run_cli,
    snapshot,
    start_cli,
)

import app.job.driver as driver
import app.job.executors.local as local_executor
from app.config import load_job
from app.job.driver import process_videos
from app.job.shards import delete_shard, shard_location


def test_two_runs_at_once_store_every_video_exactly_once(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    runs = [start_cli(archive.process_args(db, "--json")) for _ in range(2)]
    outputs = [run.communicate(timeout=300) for run in runs]
    for run, (_, err) in zip(runs, outputs):
        assert run.returncode == 0, err
    processed = Counter()
    for out, _ in outputs:
        for video in json.loads(out)["videos"]:
            assert video["status"] in ("done", "skipped", "busy"), video
            processed[video["video"]] += video["status"] == "done"
    assert set(processed.values()) == {1}  # each video analysed by one run, skipped or left busy by the other
    assert len(processed) == len(archive.clips())
    assert snapshot(db) == clean.snapshot
    assert query(db, "SELECT status FROM runs ORDER BY run_id") == [("ok",), ("ok",)]
    connection = duckdb.connect(str(db))  # the file is whole: it opens read-write and checkpoints
    connection.execute("CHECKPOINT")
    connection.close()


def test_a_reader_between_the_writers_transactions_sees_only_whole_videos(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    points = dict(query(clean.db, "SELECT video_id, count(*) FROM track_points GROUP BY 1"))
    writer = start_cli(archive.process_args(db))
    reads = 0
    seen_done = set()
    while writer.poll() is None:
        if not db.exists():
            time.sleep(0.01)
            continue
        try:
            connection = duckdb.connect(str(db), read_only=True)
        except duckdb.IOException:  # the writer is inside a transaction: try again, as any reader must
            time.sleep(0.01)
            continue
        try:
            if not connection.execute("SELECT count(*) FROM duckdb_tables() WHERE table_name = 'videos'").fetchone()[0]:
                continue
            for table in PER_VIDEO_TABLES:
                partial = connection.execute(
                    f"SELECT count(*) FROM {table} t JOIN videos v USING (video_id) WHERE v.status <> 'done'"
                ).fetchone()[0]
                assert partial == 0, f"{table}: rows of a video that is not done"
            for video_id, n in connection.execute(
                "SELECT v.video_id, count(p.video_id) FROM videos v LEFT JOIN track_points p USING (video_id) "
                "WHERE v.status = 'done' GROUP BY ALL"
            ).fetchall():
                assert n == points.get(video_id, 0), f"video {video_id} is done with {n} points"
                seen_done.add(video_id)
            reads += 1
        finally:
            connection.close()
        time.sleep(0.02)  # leave the writer room to work
    _, err = writer.communicate()
    assert writer.returncode == 0, err
    assert reads >= 3 and seen_done, f"only {reads} reads got in while the run went on"
    assert snapshot(db) == clean.snapshot


def test_a_run_that_cannot_get_the_file_gives_up_with_a_clear_line_and_changes_nothing(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    before = snapshot(db)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import duckdb, sys, time; c = duckdb.connect(sys.argv[1]); print('held', flush=True); time.sleep(120)",
            str(db),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        job = tmp_path / "impatient.toml"
        job.write_text("[output]\nlock_timeout_s = 1.0\n")
        result = run_cli(archive.process_args(db, "--job", str(job), "--force"))
    finally:
        holder.kill()
        holder.wait()
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"error: {db} is in use by another process (pid {holder.pid}); gave up after 1 s")
    assert snapshot(db) == before
    assert_no_half_written_video(db)


def test_a_video_another_run_landed_meanwhile_is_skipped_not_failed(archive, clean, tmp_path, monkeypatch):
    """Two `process --force` runs at once share a video's result shard (it is named by content and settings); the
    first to land it deletes it, and the other found it gone and failed the video, deleting the rows just stored.
    Here the first video's shard goes, and its row becomes the other run's stored result, as the task ends."""
    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    analyse = local_executor.run_video_task
    landed: list[int] = []

    def landed_by_another_run(video, zones, settings):
        outcome = analyse(video, zones, settings)
        if not landed:
            landed.append(video.video_id)
            delete_shard(shard_location(settings.staging, video), settings.staging)
            with duckdb.connect(str(db)) as connection:
                connection.execute(
                    "UPDATE videos SET status = 'done', run_id = 99, owner_pid = NULL WHERE video_id = ?",
                    [video.video_id],
                )
        return outcome

    monkeypatch.setattr(local_executor, "run_video_task", landed_by_another_run)
    report = process_videos(_forced(archive, db), [archive.videos], ["test"], progress=False, log=lambda m: None)
    (outcome,) = [o for o in report.outcomes if o.video.video_id == landed[0]]
    assert outcome.status == "skipped" and "stored by run 99 meanwhile" in outcome.error, outcome
    assert report.failed == 0 and report.exit_code == 0
    after = snapshot(db)  # every video's rows, that one's kept (its videos row names the other run)
    assert {k: v for k, v in after.items() if k != "videos"} == {
        k: v for k, v in clean.snapshot.items() if k != "videos"
    }
    assert query(db, "SELECT DISTINCT status FROM videos") == [("done",)]


def test_a_shard_that_vanishes_while_it_is_stored_fails_its_video_alone(archive, clean, tmp_path, monkeypatch):
    """The shard's files gone after the driver read its manifest (another run landed and dropped it, or a
    clean-up): one video fails with that reason, in one line, the run goes on (it was a traceback)."""
    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    read, gone = driver.read_shard, []

    def read_then_gone(staging, video):
        found = read(staging, video)
        if found is not None and not gone:
            gone.append(video.video_id)
            delete_shard(shard_location(staging, video), staging)
        return found

    monkeypatch.setattr(driver, "read_shard", read_then_gone)
    report = process_videos(_forced(archive, db), [archive.videos], ["test"], progress=False, log=lambda m: None)
    (outcome,) = [o for o in report.outcomes if o.video.video_id == gone[0]]
    assert outcome.status == "failed" and outcome.error.endswith(
        "its result shard vanished from staging while it was stored"
    )
    assert report.count("done") == len(report.outcomes) - 1 and report.exit_code == 1
    assert query(db, "SELECT status, count(*) FROM videos GROUP BY ALL ORDER BY ALL") == [
        ("done", len(report.outcomes) - 1),
        ("failed", 1),
    ]


def _forced(archive, db):
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    return replace(load_job(None, overrides), force=True)
