"""SIGINT and SIGTERM: the first stops the run after the current video, the second aborts that video; either
way the run is recorded as interrupted, nothing half-written stays, and the exit code is 128 + signal."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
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

import app.job.driver as driver
import app.job.executors.local as local_executor
from app.config import load_job
from app.job.driver import process_videos
from app.job.interrupts import Interrupts, RunAborted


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
    assert query(db, "SELECT status, videos_failed FROM runs") == [("interrupted", 1)]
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


class _SignalsWhenCollected:
    """An object whose finaliser sends this process ``signum``: the signal's handler then runs inside the
    finaliser, as it does when a signal lands while the garbage collector is at work."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        os.kill(os.getpid(), self.signum)
        time.sleep(0.01)  # the handler runs here, in the finaliser


def test_an_abort_that_lands_in_a_finaliser_is_raised_again_outside_it():
    """Python drops an exception raised in a finaliser ("Exception ignored in ..."); seen in a CI run, where the
    second SIGTERM came while a weakref callback ran and the video it was to abort went on and was stored."""
    hook = sys.unraisablehook
    with Interrupts(lambda line: None) as interrupts:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert interrupts.stop_requested
        with pytest.raises(RunAborted) as raised:
            _SignalsWhenCollected(signal.SIGTERM)  # collected at once: its finaliser gets the second signal
            for _ in range(100):
                time.sleep(0.001)
        assert raised.value.signum == signal.SIGTERM
    assert sys.unraisablehook is hook


def test_an_abort_the_job_got_is_not_raised_again_later():
    """The abort raised again after a finaliser dropped it is sent by a thread a moment later: once the job has
    it (or the block is left) that thread must send nothing, or a later 'already aborting' line, or under the
    default SIGINT handler a KeyboardInterrupt, would land in the clean-up."""
    lines: list[str] = []
    with Interrupts(lines.append) as interrupts:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        _SignalsWhenCollected(signal.SIGINT)  # dropped: raised again in RAISE_AGAIN_AFTER_S
        interrupts.received()  # the job caught it at a check() first
    for _ in range(200):  # past RAISE_AGAIN_AFTER_S, with the default SIGINT handler back
        time.sleep(0.001)
    assert lines[1:] == ["SIGINT: aborting the current video; nothing of it will be stored"]


def test_an_abort_dropped_while_the_shard_is_read_stores_nothing(archive, tmp_path, monkeypatch):
    """The check before the shard's transaction: an abort a finaliser dropped while the driver read the shard came
    back inside the (shielded) write, and the video was stored."""
    analyse, read = local_executor.run_video_task, driver.read_shard

    def first_signal(*task):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        return analyse(*task)

    def read_then_second_signal(staging, video):
        found = read(staging, video)
        if found is not None:
            _SignalsWhenCollected(signal.SIGTERM)
        return found

    monkeypatch.setattr(local_executor, "run_video_task", first_signal)
    monkeypatch.setattr(driver, "read_shard", read_then_second_signal)
    db = tmp_path / "traffic.duckdb"
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    report = process_videos(load_job(None, overrides), [archive.videos], ["test"], progress=False, log=lambda m: None)
    assert report.exit_code == 143
    assert query(db, "SELECT status FROM videos") == [("failed",)]
    assert query(db, "SELECT status, videos_ok, videos_failed FROM runs") == [("interrupted", 0, 1)]


def test_other_exceptions_of_finalisers_still_reach_the_usual_hook(monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: seen.append(type(unraisable.exc_value)))

    class Broken:
        def __del__(self) -> None:
            raise ValueError("a finaliser's own error")

    with Interrupts(lambda line: None):
        Broken()
    assert seen == [ValueError]


def test_a_second_signal_in_a_finaliser_during_a_video_still_aborts_it(archive, tmp_path, monkeypatch):
    """The whole run, in this process: the two signals land in finalisers while the first video is analysed."""
    analyse = local_executor.run_video_task

    def signalled_twice(*task):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        _SignalsWhenCollected(signal.SIGTERM)
        return analyse(*task)

    monkeypatch.setattr(local_executor, "run_video_task", signalled_twice)
    db = tmp_path / "traffic.duckdb"
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    lines: list[str] = []
    report = process_videos(load_job(None, overrides), [archive.videos], ["test"], progress=False, log=lines.append)
    assert report.exit_code == 143, lines
    assert "SIGTERM: aborting the current video; nothing of it will be stored" in lines
    rows = query(db, "SELECT status, error FROM videos")
    assert len(rows) == 1 and rows[0][0] == "failed", rows
    assert rows[0][1].startswith("interrupted: SIGTERM stopped run 1 before this video was stored")
    assert_no_half_written_video(db)


def test_an_abort_during_a_database_write_waits_for_it_and_says_so():
    lines: list[str] = []
    with Interrupts(lines.append) as interrupts:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        with interrupts.shielded():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            interrupts.check()  # still inside the write: nothing raised
        with pytest.raises(RunAborted):
            interrupts.check()
        interrupts.received()
        interrupts.check()  # got: the job is cleaning up
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
    assert lines[1:] == [
        "SIGTERM: aborting the current video once the database write in progress ends (a video it stores stays stored)",
        "SIGTERM: already aborting, cleaning up the current video",
    ]
