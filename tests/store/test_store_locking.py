"""Two processes, one DuckDB file: the second waits for the first, then gives up with a clear error."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import duckdb
import pytest

from app.errors import DatabaseError
from app.store import Database, manifest, queries

HOLDER = """
import sys, duckdb
connection = duckdb.connect(sys.argv[1])
print("holding", flush=True)
sys.stdin.readline()
connection.close()
print("released", flush=True)
"""


def _hold(path: Path) -> subprocess.Popen:
    """A process that opens the file read-write and keeps it open until it reads a line on its stdin."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout.readline().strip() == "holding"
    return holder


def _release(holder: subprocess.Popen) -> None:
    holder.stdin.write("release\n")
    holder.stdin.flush()
    assert holder.stdout.readline().strip() == "released"


def test_a_held_file_times_out_with_the_holders_pid(db: Database) -> None:
    holder = _hold(db.path)
    try:
        waiting = Database(db.path, lock_timeout_s=0.5)
        started = time.monotonic()
        with pytest.raises(DatabaseError, match=rf"in use by another process \(pid {holder.pid}\)"):
            waiting.run(queries.status_summary)
        assert time.monotonic() - started >= 0.5  # it gives up only once the timeout has passed
    finally:
        holder.kill()
        holder.wait()


def test_the_second_process_gets_in_when_the_holder_releases(db: Database, monkeypatch) -> None:
    """Event-driven: the holder lets go only once the waiter has found the file locked and backed off."""
    holder = _hold(db.path)
    backed_off = threading.Event()
    real_sleep = time.sleep

    def sleep(seconds: float) -> None:
        backed_off.set()
        real_sleep(seconds)

    monkeypatch.setattr("app.store.database.time.sleep", sleep)
    try:
        waiting = Database(db.path, lock_timeout_s=60)
        outcome: dict = {}
        waiter = threading.Thread(
            target=lambda: outcome.update(run_id=waiting.run(manifest.begin_run, ["waited"], "{}", "0"))
        )
        waiter.start()
        assert backed_off.wait(timeout=60)  # it really met the holder's lock
        assert "run_id" not in outcome
        _release(holder)
        waiter.join(timeout=60)
        assert waiting.run(queries.status_summary)["runs"][0]["run_id"] == outcome["run_id"]
    finally:
        holder.kill()
        holder.wait()


def test_the_file_is_released_between_operations(db: Database) -> None:
    """Database never keeps the file open, so another process can open it between two calls."""
    db.run(manifest.begin_run, ["first"], "{}", "0")
    holder = _hold(db.path)  # fails to start if this process still held the file
    _release(holder)
    holder.wait()
    assert holder.returncode == 0


WRITER = """
import sys
sys.path[:0] = [sys.argv[3], sys.argv[4]]
from pathlib import Path
from app.store import Database, manifest, results
from store_builders import make_events, make_result, make_video
db = Database(Path(sys.argv[1]), lock_timeout_s=30)
summary, points = make_result(50, 40)
for i in range(6):
    video = make_video(f"{sys.argv[2]}-{i}.mp4")
    db.run(manifest.claim_video, video, 1, True, lambda pid, host: True)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)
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
    summary = db.run(queries.status_summary)
    assert summary["videos_by_status"]["done"] == 12
    assert summary["track_points"] == 12 * 50 * 40


OPENS = """
import sys, duckdb
try:
    duckdb.connect(sys.argv[1]).close()
    print("opened")
except duckdb.IOException:
    print("locked")
"""


def _other_process_opens(path: Path) -> str:
    done = subprocess.run([sys.executable, "-c", OPENS, str(path)], capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_kept_open_holds_the_file_between_its_transactions_and_each_still_commits(db: Database) -> None:
    """Inside kept_open the file stays open between transactions (another process finds it locked), each
    transaction commits or rolls back alone, and on leaving the file is free again."""
    with db.kept_open():
        db.run(manifest.begin_run, ["first"], "{}", "test")
        assert _other_process_opens(db.path) == "locked"  # between two transactions
        with pytest.raises(RuntimeError), db.transaction() as connection:
            manifest.begin_run(connection, ["second"], "{}", "test")
            raise RuntimeError("rolled back alone")
    assert _other_process_opens(db.path) == "opened"
    with duckdb.connect(str(db.path), read_only=True) as connection:
        assert connection.execute("SELECT argv FROM runs").fetchall() == [('["first"]',)]


def test_kept_open_on_a_missing_file_creates_nothing(tmp_path: Path) -> None:
    db = Database(tmp_path / "none.duckdb")
    with db.kept_open():
        assert not db.path.exists()
    assert not db.path.exists()
