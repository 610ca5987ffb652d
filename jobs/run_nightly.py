#!/usr/bin/env python3
"""Nightly wrapper: run ``traffic-job process --job JOB`` with its output in a size-capped, rotating log file,
and exit with the job's own exit code. Its output is no terminal, so the job logs plain lines (no progress bars):
a line as each video starts, one as it ends (status, frames, tracks, seconds), one a minute on a long video.

Used by jobs/traffic-job.service (systemd) and jobs/traffic-job.cron. Standard library only, so it runs with the
job's virtual environment or any Python 3.10+.

    python jobs/run_nightly.py --job jobs/nightly.toml --log /var/log/traffic-job/nightly.log [-- EXTRA ARGS]

Exit codes are the job's: 0 every video ok or skipped, 1 some videos failed (each with its error in the
``videos`` table and in the log), 2 configuration or database error (nothing written), 130/143 stopped by
SIGINT/SIGTERM; 75 when ``--lock`` is given and another wrapper holds that lock (nothing started).

Signals: the job runs in its own process group, so a terminal's Ctrl-C or cron's or systemd's SIGTERM reaches
it once, through this wrapper (with systemd, use ``KillMode=mixed`` so only the wrapper gets the signal). The
first SIGINT/SIGTERM makes the job finish the video it is in and stop; a second aborts that video, storing
nothing of it; SIGKILL (systemd's last resort after TimeoutStopSec) is safe too: the next run cleans up.
"""

from __future__ import annotations

import argparse
import fcntl
import logging
import logging.handlers
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

EX_TEMPFAIL = 75
"""sysexits.h: another run holds the lock; try again later."""

DRAIN_S = 2.0
"""Seconds the wrapper keeps reading the job's output after the job exited."""


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--job", type=Path, required=True, help="Job file (TOML) given to `traffic-job process`.")
    parser.add_argument("--log", type=Path, required=True, help="Log file; rotated when it reaches --max-bytes.")
    parser.add_argument("--max-bytes", type=int, default=10 * 1024 * 1024, help="Rotate at this size (10 MiB).")
    parser.add_argument("--backups", type=int, default=10, help="Rotated files kept: LOG.1 ... LOG.N (10).")
    parser.add_argument("--lock", type=Path, help="Skip the run (exit 75) while another wrapper holds this lock.")
    parser.add_argument(
        "--traffic-job",
        dest="traffic_job",
        help="The traffic-job executable (default: the one beside this Python, else the one on PATH).",
    )
    parser.add_argument("extra", nargs="*", help="More arguments for `traffic-job process` (after --).")
    return parser.parse_args(argv)


def _logger(path: Path, max_bytes: int, backups: int) -> logging.Logger:
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.handlers.RotatingFileHandler(path, maxBytes=max_bytes, backupCount=backups, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger = logging.getLogger("traffic-job-nightly")
    logger.handlers[:] = [handler]
    logger.setLevel(logging.INFO)
    logger.propagate = False
    return logger


def _executable(choice: str | None) -> str | None:
    if choice:
        return choice
    beside = Path(sys.executable).with_name("traffic-job")
    return str(beside) if beside.is_file() else shutil.which("traffic-job")


def _log_lines(stream, log: logging.Logger) -> None:
    for line in stream:
        log.info("job: %s", line.rstrip("\n"))


def main(argv: list[str] | None = None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    log = _logger(args.log, args.max_bytes, args.backups)
    if args.lock is not None:
        try:
            lock = args.lock.open("a")
        except OSError as exc:
            log.error("cannot open the lock file %s: %s", args.lock, exc.strerror or exc)
            print(f"cannot open the lock file {args.lock}: {exc.strerror or exc}; see {args.log}", file=sys.stderr)
            return 2
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.warning("another nightly run holds %s; not starting", args.lock)
            return EX_TEMPFAIL
    executable = _executable(args.traffic_job)
    if executable is None:
        log.error("traffic-job not found beside %s nor on PATH", sys.executable)
        print(f"traffic-job not found; see {args.log}", file=sys.stderr)
        return 2
    # Not --quiet: without a terminal the job writes whole lines, one as each video starts and one as it ends.
    command = [executable, "process", "--job", str(args.job), *args.extra]
    log.info("start: %s", " ".join(command))
    started = time.monotonic()
    try:
        child = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            start_new_session=True,  # signals reach the job only through us, once each
        )
    except OSError as exc:  # --traffic-job names no program it can run
        log.error("cannot start %s: %s", executable, exc.strerror or exc)
        print(f"cannot start {executable}: {exc.strerror or exc}; see {args.log}", file=sys.stderr)
        return 2

    def forward(signum: int, frame: object) -> None:
        log.warning("%s received; passing it to the job (pid %d)", signal.Signals(signum).name, child.pid)
        if child.poll() is None:
            child.send_signal(signum)

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, forward)
    assert child.stdout is not None
    reader = threading.Thread(target=_log_lines, args=(child.stdout, log), daemon=True)
    reader.start()
    returncode = child.wait()
    # Anything the job started and left behind (a killed job's worker processes) may hold its output open:
    # take what is already written, then stop listening instead of waiting for them.
    reader.join(timeout=DRAIN_S)
    if reader.is_alive():
        log.warning("processes left by the job still hold its output; not waiting for them")
    code = 128 - returncode if returncode < 0 else returncode  # killed by signal N: 128 + N, as a shell says
    log.log(logging.INFO if code == 0 else logging.WARNING, "exit %d after %.1f s", code, time.monotonic() - started)
    if code != 0:  # cron mails, and the journal keeps, only what goes wrong
        print(f"traffic-job process exited {code}; see {args.log}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
