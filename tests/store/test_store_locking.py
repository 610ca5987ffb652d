"""Two processes, one DuckDB file: the second waits for the first, then gives up with a clear error."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.errors import DatabaseError
from app.store import Database

HOLDER = """
import sys, time, duckdb
connection = duckdb.connect(sys.argv[1])
print("holding", flush=True)
time.sleep(float(sys.argv[2]))
connection.close()
print("released", flush=True)
"""


def _hold(path: Path, seconds: float) -> subprocess.Popen:
    """A process that opens the file read-write and keeps it open for ``seconds``."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(path), str(seconds)], stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout.readline().strip() == "holding"
    return holder


def test_a_held_file_times_out_with_the_holders_pid(db: Database) -> None:
    holder = _hold(db.path, 30)
    try:
        waiting = Database(db.path, lock_timeout_s=0.5)
        started = time.monotonic()
        with pytest.raises(DatabaseError, match=rf"in use by another process \(pid {holder.pid}\)"):
            waiting.status_summary()
        assert 0.5 <= time.monotonic() - started < 5
    finally:
        holder.kill()
        holder.wait()


def test_the_second_process_gets_in_when_the_holder_releases(db: Database) -> None:
    holder = _hold(db.path, 1.0)
    try:
        waiting = Database(db.path, lock_timeout_s=20)
        started = time.monotonic()
        run_id = waiting.begin_run(["waited"], "{}", "0")
        waited = time.monotonic() - started
        assert holder.stdout.readline().strip() == "released"
        assert waited >= 0.5  # it really waited for the holder
        assert waiting.status_summary()["runs"][0]["run_id"] == run_id
    finally:
        holder.kill()
        holder.wait()


def test_the_file_is_released_between_operations(db: Database) -> None:
    """Database never keeps the file open, so another process can open it between two calls."""
    db.begin_run(["first"], "{}", "0")
    holder = _hold(db.path, 0)  # fails to start if this process still held the file
    holder.wait()
    assert holder.returncode == 0


WRITER = """
import sys
sys.path[:0] = [sys.argv[3], sys.argv[4]]
from pathlib import Path
from app.store import Database
from store_builders import make_events, make_result, make_video
db = Database(Path(sys.argv[1]), lock_timeout_s=30)
summary, points = make_result(50, 40)
for i in range(6):
    video = make_video(f"{sys.argv[2]}-{i}.mp4")
    db.mark_processing(video, 1)
    db.write_video_result(video, summary, points, make_events(), 1)
"""


def test_two_processes_writing_at_once_take_turns(db: Database) -> None:
    root, here = str(Path(__file__).resolve().parents[2]), str(Path(__file__).resolve().parent)
    writers = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER, str(db.path), name, root, here], stderr=subprocess.PIPE, text=True
        )
        for name in ("a", "b")
    ]
    for writer in writers:
        _, err = writer.communicate(timeout=60)
        assert writer.returncode == 0, err
    summary = db.status_summary()
    assert summary["videos_by_status"]["done"] == 12
    assert summary["track_points"] == 12 * 50 * 40
