"""Session fixtures of the reliability tests: generated archives and the databases of their clean runs."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from rel_support import Archive, make_archive, per_video_snapshot, snapshot, start_cli


@dataclass(frozen=True)
class CleanRun:
    """An uninterrupted run of an archive into a new database: the reference every faulty run must reach."""

    db: Path
    snapshot: dict
    per_video: dict
    wall_s: float
    first_write_s: float
    """Seconds from the start of the process until the database file appeared."""


def _clean_run(archive: Archive, db: Path) -> CleanRun:
    started = time.monotonic()
    process = start_cli(archive.process_args(db))
    first_write = None
    while process.poll() is None:
        if first_write is None and db.exists():
            first_write = time.monotonic() - started
        time.sleep(0.01)
    out, err = process.communicate()
    assert process.returncode == 0, err
    wall = time.monotonic() - started
    return CleanRun(db, snapshot(db), per_video_snapshot(db), wall, first_write or wall)


@pytest.fixture(scope="session")
def archive(tmp_path_factory) -> Archive:
    """Six 3-second clips of two cameras, with detections and camera files."""
    return make_archive(tmp_path_factory.mktemp("archive"), {"cam1": 3, "cam2": 3})


@pytest.fixture(scope="session")
def clean(archive: Archive, tmp_path_factory) -> CleanRun:
    return _clean_run(archive, tmp_path_factory.mktemp("clean") / "traffic.duckdb")


@pytest.fixture(scope="session")
def slow_archive(tmp_path_factory) -> Archive:
    """Two 120-second clips: long enough to signal a run twice while it is inside a video. 10 s clips left too
    little time between the two signals on a busy machine, and so did 20 s clips once in CI (about 2 s of
    processing each: the second signal came while the video was landing, shielded, so it stayed done), and 40 s
    clips once the job got faster (about 1.5 s each on the 2-core CI machine)."""
    return make_archive(tmp_path_factory.mktemp("slow_archive"), {"cam3": 2}, duration_s=120.0, seed=50)


@pytest.fixture(scope="session")
def slow_clean(slow_archive: Archive, tmp_path_factory) -> CleanRun:
    return _clean_run(slow_archive, tmp_path_factory.mktemp("slow_clean") / "traffic.duckdb")
