"""SIGINT and SIGTERM: the first stops the run after the current video, the second aborts that video; either
way the run is recorded as interrupted, nothing half-written stays, and the exit code is 128 + signal."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import threading
import time

import pytest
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


class _Stderr:
    """Collects a running process's stderr in a thread, so a test can wait for a line."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.text = ""
        self._thread = threading.Thread(target=self._read, args=(process,), daemon=True)
        self._thread.start()

    def _read(self, process: subprocess.Popen) -> None:
        for line in process.stderr:
            self.text += line

    def join(self) -> str:
        self._thread.join(timeout=30)
        return self.text


def _signal_inside_a_video(args: list[str], db, signum: int, twice: bool) -> tuple[subprocess.Popen, str, str]:
    process = start_cli([arg for arg in args if arg != "--quiet"])  # its lines say where the run is
    stderr = _Stderr(process)
    # the first video's start line (stderr is no terminal): polling the database for its claim contended with the
    # job for the file, and on a busy machine first saw the claim of the last video, which a signal lets finish.
    # Then a moment more, so that the signal finds the video handed to the tracker (about 2 s of work)
    assert wait_for(lambda: "started (detect and track)" in stderr.text or process.poll() is not None, timeout=60)
    time.sleep(0.3)
    assert process.poll() is None and "[1/" not in stderr.text, stderr.join()
    assert processing_rows(db) == 1
    process.send_signal(signum)
    if twice:  # a second signal only counts once the first was handled (pending signals merge)
        assert wait_for(lambda: "stopping after the current video" in stderr.text, timeout=30)
        process.send_signal(signum)
    stdout = process.stdout.read()
    process.wait(timeout=60)
    return process, stderr.join(), stdout


@pytest.mark.parametrize(
    "signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=["SIGTERM", "SIGINT", "SIGHUP (a closed terminal)"]
)
def test_first_signal_finishes_the_current_video_then_stops(slow_archive, slow_clean, tmp_path, signum):
    if signum == signal.SIGHUP and signal.getsignal(signal.SIGHUP) == signal.SIG_IGN:
        pytest.skip("SIGHUP is ignored here (the tests run under nohup), and so by the job, as it should be")
    db = tmp_path / "traffic.duckdb"
    process, stderr, stdout = _signal_inside_a_video(slow_archive.process_args(db, "--json"), db, signum, twice=False)
    assert process.returncode == 128 + signum, stderr
    summary = json.loads(stdout)
    assert (summary["interrupted_by"], summary["videos_left"]) == (signal.Signals(signum).name, 1)
    assert f"{signal.Signals(signum).name}: stopping after the current video" in stderr
    assert query(db, "SELECT status FROM runs") == [("interrupted",)]
    statuses = dict(query(db, "SELECT video_id, status FROM videos"))
    assert list(statuses.values()) == ["done"]  # the one it was in, finished; the others not started
    assert_no_half_written_video(db)
    for video_id in statuses:
        assert per_video_snapshot(db)[video_id] == slow_clean.per_video[video_id]
    if signum == signal.SIGTERM:
        rerun = run_cli(slow_archive.process_args(db))
        assert rerun.returncode == 0, rerun.stderr
        assert snapshot(db) == slow_clean.snapshot


def test_second_sigterm_aborts_the_current_video_without_residue(slow_archive, slow_clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    process, stderr, _ = _signal_inside_a_video(slow_archive.process_args(db), db, signal.SIGTERM, twice=True)
    assert process.returncode == 143, stderr
    assert "aborting the current video" in stderr
    assert query(db, "SELECT status FROM runs") == [("interrupted",)]
    rows = query(db, "SELECT status, error FROM videos")
    assert len(rows) == 1 and rows[0][0] == "failed"
    assert rows[0][1].startswith("interrupted: SIGTERM stopped run 1 before this video was stored")
    assert_no_half_written_video(db)
    assert processing_rows(db) == 0
    rerun = run_cli(slow_archive.process_args(db))
    assert rerun.returncode == 0, rerun.stderr
    assert snapshot(db) == slow_clean.snapshot


def test_aborting_a_reprocess_puts_the_previous_result_back(slow_archive, slow_clean, tmp_path):
    """--force reprocesses done videos; aborting one mid-way must not cost the result it already had."""
    db = tmp_path / "traffic.duckdb"
    shutil.copy(slow_clean.db, db)
    process, stderr, _ = _signal_inside_a_video(
        slow_archive.process_args(db, "--force"), db, signal.SIGTERM, twice=True
    )
    assert process.returncode == 143, stderr
    assert query(db, "SELECT status FROM runs ORDER BY run_id") == [("ok",), ("interrupted",)]
    assert snapshot(db) == slow_clean.snapshot  # every video done, with its rows, as before the run
