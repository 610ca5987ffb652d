"""The statistics views give bit-identical figures for the same stored rows whatever order they landed in
(migration 0012): two runs landing the same videos in another order must not give two reports."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

import duckdb
import numpy as np

from app.store import Database

START = datetime(2024, 5, 6, 7, 0)


def _rows(seed: int) -> tuple[list[tuple], list[tuple]]:
    """Crossings and zone visits of one video whose speeds and dwells have many significant digits, so that
    adding them in another order rounds differently."""
    rng = np.random.default_rng(seed)
    crossings = [
        (1, i, "main", "northbound", i, START + timedelta(seconds=i), "car", float(s), None)
        for i, s in enumerate(rng.uniform(20.0, 90.0, 300))
    ]
    visits = [
        (1, i, "stop", START + timedelta(seconds=i), START + timedelta(seconds=i + 1), float(d), False, "car")
        for i, d in enumerate(rng.uniform(1.0, 300.0, 300))
    ]
    return crossings, visits


def _stats(path: Path, crossings: list[tuple], visits: list[tuple]) -> tuple[list[tuple], list[tuple]]:
    Database(path).ensure_schema()
    with duckdb.connect(str(path)) as connection:
        connection.execute(
            "INSERT INTO videos (video_id, camera_id, path, sha256, status) VALUES (1, 'c', 'v', 'h', 'done')"
        )
        connection.executemany("INSERT INTO line_crossings VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", crossings)
        connection.executemany("INSERT INTO zone_visits VALUES (?, ?, ?, ?, ?, ?, ?, ?)", visits)
        return (
            connection.execute("SELECT * FROM speed_stats ORDER BY ALL").fetchall(),
            connection.execute("SELECT * FROM dwell_stats ORDER BY ALL").fetchall(),
        )


def test_speed_and_dwell_means_do_not_depend_on_the_order_rows_were_stored_in(tmp_path: Path) -> None:
    crossings, visits = _rows(seed=7)
    forward = _stats(tmp_path / "forward.duckdb", crossings, visits)
    backward = _stats(tmp_path / "backward.duckdb", crossings[::-1], visits[::-1])
    assert forward == backward  # exact: every bit of every mean
    (speeds,), (dwells,) = forward
    assert speeds[4] == 300 and abs(speeds[5] - np.mean([c[7] for c in crossings])) < 1e-9
    assert abs(dwells[5] - np.mean([v[5] for v in visits])) < 1e-9
