"""A log that can no longer be written (its pipe closed: `process ... 2>&1 | head -2`, a killed wrapper) loses
its lines, not the night's work: every video is still processed and stored."""

from __future__ import annotations

import subprocess

from rel_support import TRAFFIC_JOB, query, snapshot


def test_a_closed_log_pipe_loses_lines_not_videos(archive, clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    args = [a for a in archive.process_args(db) if a != "--quiet"]  # a log line per video, and progress
    process = subprocess.Popen([str(TRAFFIC_JOB), *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert process.stderr is not None
    process.stderr.close()  # the reader went away before the first line
    assert process.wait(timeout=300) == 0
    assert query(db, "SELECT status, count(*) FROM videos GROUP BY ALL") == [("done", 6)]
    assert query(db, "SELECT status FROM runs") == [("ok",)]
    assert snapshot(db) == clean.snapshot
