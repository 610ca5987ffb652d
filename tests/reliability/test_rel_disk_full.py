"""A full disk stops the run with one line naming the path (exit 2), leaves the database consistent, and the
next run on a disk with room finishes the job and closes the stopped run."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from rel_support import per_video_snapshot, query, run_cli


@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MiB tmpfs: room for the schema and a claim, not for a video's result."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {done.stderr.decode().strip()[:80]}")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_is_one_line_exit_2_and_the_next_run_finishes(archive, clean, tiny_disk, tmp_path):
    full = run_cli(archive.process_args(tiny_disk / "traffic.duckdb"))
    assert full.returncode == 2, full.stderr
    lines = full.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "no space left on device" in lines[0], lines
    assert str(tiny_disk) in lines[0]
    db = tmp_path / "traffic.duckdb"
    shutil.copy(tiny_disk / "traffic.duckdb", db)
    rerun = run_cli(archive.process_args(db))
    assert rerun.returncode == 0, rerun.stderr
    assert per_video_snapshot(db) == clean.per_video
    statuses = query(db, "SELECT status FROM runs ORDER BY run_id")
    assert statuses[-1] == ("ok",) and ("running",) not in statuses, statuses


def test_a_full_staging_disk_is_named_on_the_video_it_stopped(archive, tiny_disk, tmp_path):
    """The result shard, not the database, found no space: the video it stopped says so, not that the database
    became unavailable."""
    (tiny_disk / "staging").mkdir()
    with (tiny_disk / "filler").open("wb") as filler:  # the disk full, as a night's other writers leave it
        try:
            while True:
                filler.write(b"\0" * 65536)
                filler.flush()
        except OSError:
            pass
    db = tmp_path / "traffic.duckdb"
    full = run_cli(archive.process_args(db, "--staging", str(tiny_disk / "staging")))
    assert full.returncode == 2 and "no space left on device for the result shard" in full.stderr, full.stderr
    errors = [error for (error,) in query(db, "SELECT error FROM videos WHERE error IS NOT NULL")]
    assert errors and all("no space left on device for the result shard" in error for error in errors), errors
    assert all(error.startswith("interrupted: run 1 stopped on: ") for error in errors), errors  # not its own error
    assert query(db, "SELECT status, videos_ok, videos_failed FROM runs") == [("failed", 0, len(errors))]
