"""jobs/: the wrapper logs to a rotating file and exits with the job's code; the systemd units and the cron
line start that wrapper nightly."""

from __future__ import annotations

import configparser
import fcntl
import re
import signal
import subprocess
import sys
from pathlib import Path

from rel_support import REPO, processing_rows, query, wait_for

WRAPPER = REPO / "jobs" / "run_nightly.py"


def _job(tmp_path: Path, archive, db: Path, extra: str = "") -> Path:
    job = tmp_path / "nightly.toml"
    job.write_text(
        f'[input]\nfolders = ["{archive.videos}"]\n'
        f'[output]\ndatabase = "{db}"\nzones = "{archive.zones}"\n'
        f'[detector]\ndetections_dir = "{archive.detections}"\n{extra}'
    )
    return job


def _wrapper(*args: str) -> list[str]:
    return [sys.executable, str(WRAPPER), *args]


def test_the_wrapper_logs_to_a_rotating_file_and_returns_the_jobs_exit_code(archive, clean, tmp_path):
    db, log = tmp_path / "traffic.duckdb", tmp_path / "logs" / "nightly.log"
    ok = subprocess.run(
        _wrapper("--job", str(_job(tmp_path, archive, db)), "--log", str(log), "--max-bytes", "400", "--backups", "2"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    assert ok.stderr == ""  # quiet on success: cron mails nothing
    logs = sorted(p.name for p in log.parent.iterdir())
    assert logs == ["nightly.log", "nightly.log.1", "nightly.log.2"]  # rotated at 400 bytes, two kept
    assert all(p.stat().st_size < 1000 for p in log.parent.iterdir())
    assert "exit 0 after" in log.read_text()
    assert query(db, "SELECT status FROM runs") == [("ok",)]

    bad = _job(tmp_path, archive, db, extra="[tracker]\nn_init = 0\n")
    refused = subprocess.run(
        _wrapper("--job", str(bad), "--log", str(log)), capture_output=True, text=True, timeout=300
    )
    assert refused.returncode == 2
    assert refused.stderr.strip() == f"traffic-job process exited 2; see {log}"
    text = log.read_text()
    assert "tracker.n_init" in text and "exit 2 after" in text


def test_the_nightly_log_has_no_carriage_return_and_a_few_lines_per_video(archive, tmp_path):
    db, log = tmp_path / "traffic.duckdb", tmp_path / "nightly.log"
    ok = subprocess.run(
        _wrapper("--job", str(_job(tmp_path, archive, db)), "--log", str(log)),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    text = log.read_text()
    assert "\r" not in text
    for video in archive.clips():
        lines = [line for line in text.splitlines() if str(video) in line]
        assert 2 <= len(lines) <= 3, text
        assert lines[0].endswith(f"job: {video}: started (detect and track)"), lines[0]
        assert re.search(rf"job: \[\d/\d\] {re.escape(str(video))}: done, \d+ frames, \d+ tracks, [\d.]+ s$", lines[-1])


def test_sigterm_to_the_wrapper_reaches_the_job_once(slow_archive, tmp_path):
    """Once: the job finishes the video it is in (a second signal would abort it) and exits 143."""
    db, log = tmp_path / "traffic.duckdb", tmp_path / "nightly.log"
    wrapper = subprocess.Popen(
        _wrapper("--job", str(_job(tmp_path, slow_archive, db)), "--log", str(log)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert wait_for(lambda: processing_rows(db) > 0 or wrapper.poll() is not None, timeout=60)
    wrapper.send_signal(signal.SIGTERM)
    _, err = wrapper.communicate(timeout=120)
    assert wrapper.returncode == 143, err
    assert query(db, "SELECT status FROM videos") == [("done",)]
    assert query(db, "SELECT status FROM runs") == [("interrupted",)]
    text = log.read_text()
    assert text.count("stopping after the current video") == 1 and "aborting" not in text


def test_a_held_lock_skips_the_night_with_exit_75(tmp_path):
    lock = tmp_path / "nightly.lock"
    with lock.open("a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        skipped = subprocess.run(
            _wrapper("--job", str(tmp_path / "unused.toml"), "--log", str(tmp_path / "n.log"), "--lock", str(lock)),
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert skipped.returncode == 75
    assert "another nightly run holds" in (tmp_path / "n.log").read_text()


def test_systemd_units_and_cron_line_run_the_wrapper_nightly():
    service = configparser.ConfigParser(strict=False, interpolation=None)
    service.read(REPO / "jobs" / "traffic-job.service")
    exec_start = service["Service"]["ExecStart"]
    assert "jobs/run_nightly.py" in exec_start and "--job" in exec_start and "--log" in exec_start
    assert service["Service"]["Type"] == "oneshot"
    assert service["Service"]["KillMode"] == "mixed"  # SIGTERM to the wrapper only, which passes it on once
    timer = configparser.ConfigParser(strict=False, interpolation=None)
    timer.read(REPO / "jobs" / "traffic-job.timer")
    assert timer["Timer"]["OnCalendar"] == "*-*-* 01:30:00"
    assert timer["Timer"]["Unit"] == "traffic-job.service"
    cron = [
        line
        for line in (REPO / "jobs" / "traffic-job.cron").read_text().splitlines()
        if line and not line.startswith("#") and "=" not in line.split()[0]
    ]
    assert len(cron) == 1
    minute, hour, dom, month, dow, user, *command = cron[0].split()
    assert (minute, hour, dom, month, dow) == ("30", "1", "*", "*", "*")
    assert re.fullmatch(r"[a-z_][a-z0-9_-]*", user)
    assert any(part.endswith("jobs/run_nightly.py") for part in command)


def test_a_wrapper_that_cannot_start_says_why_in_its_log_and_in_one_line(tmp_path):
    job, log = tmp_path / "job.toml", tmp_path / "nightly.log"
    job.write_text("")
    for args, why in (
        (("--traffic-job", str(tmp_path / "nonexistent")), f"cannot start {tmp_path / 'nonexistent'}: No such file"),
        (
            ("--lock", str(tmp_path / "missing" / "x.lock")),
            f"cannot open the lock file {tmp_path / 'missing' / 'x.lock'}",
        ),
    ):
        done = subprocess.run(_wrapper("--job", str(job), "--log", str(log), *args), capture_output=True, text=True)
        assert done.returncode == 2 and why in done.stderr and "Traceback" not in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and why in log.read_text()
