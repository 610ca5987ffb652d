"""``--workers N`` under a killed driver: the worker processes (and the forkserver and resource tracker they keep
alive) end with the driver, and the nightly wrapper never waits on processes a killed job left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from rel_support import REPO, per_video_snapshot, processing_rows, run_cli, start_cli, wait_for

WRAPPER = REPO / "jobs" / "run_nightly.py"


def _session(sid: int) -> list[int]:
    """Pids of the processes whose session id is ``sid`` (a process started with ``start_new_session``)."""
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) ": state ppid pgrp session ...
        if fields[0] != "Z" and int(fields[3]) == sid:
            members.append(int(entry.name))
    return members


def test_a_good_run_with_workers_prints_nothing_on_stderr(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    result = run_cli(archive.process_args(db, "--workers", "2"))
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no semaphore-leak warnings nor tracebacks of stopped workers
    assert per_video_snapshot(db) == clean.per_video


def test_sigkill_of_the_driver_ends_its_worker_processes(slow_archive, tmp_path):
    db = tmp_path / "traffic.duckdb"
    driver = start_cli(slow_archive.process_args(db, "--workers", "2"), start_new_session=True)
    try:
        # Both clips claimed, so both workers were started; the driver, forkserver, tracker and workers run.
        assert wait_for(lambda: processing_rows(db) == 2 or driver.poll() is not None, timeout=60)
        assert wait_for(lambda: len(_session(driver.pid)) >= 4, timeout=30), _session(driver.pid)
        driver.send_signal(signal.SIGKILL)
        driver.wait()  # not its pipes: orphans would hold them open
        assert wait_for(lambda: not _session(driver.pid), timeout=10, interval=0.1), (
            f"still running after the driver was killed: {_session(driver.pid)}"
        )
    finally:
        for pid in _session(driver.pid):
            os.kill(pid, signal.SIGKILL)
        driver.stdout.close()
        driver.stderr.close()


def test_the_wrapper_returns_when_the_job_exits_though_an_orphan_holds_its_output(tmp_path):
    orphan_pid = tmp_path / "orphan.pid"
    fake_job = tmp_path / "traffic-job"
    fake_job.write_text(f"#!/bin/sh\necho working\nsleep 120 &\necho $! > {orphan_pid}\nexit 1\n")
    fake_job.chmod(0o755)
    log = tmp_path / "nightly.log"
    try:
        done = subprocess.run(
            [
                sys.executable,
                str(WRAPPER),
                "--job",
                str(tmp_path / "job.toml"),
                "--log",
                str(log),
                "--traffic-job",
                str(fake_job),
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert done.returncode == 1
        text = log.read_text()
        assert "job: working" in text and "not waiting for them" in text and "exit 1 after" in text
    finally:
        if orphan_pid.exists():
            os.kill(int(orphan_pid.read_text()), signal.SIGKILL)
