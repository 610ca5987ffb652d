"""``flows_in(bucket, t_from, t_to)`` (migration 0009) holds exactly the rows of ``flows(bucket)`` whose interval
starts in ``[t_from, t_to)``, reviews applied, for any bounds (on interval boundaries or not, or NULL)."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pyarrow as pa
import pytest
import sqlalchemy as sa
from store_builders import RECORDED_AT, make_result, make_video

from app.store import Database, results
from app.store.times import utc_now

T0 = RECORDED_AT


def _crossings(n: int, seed: int) -> pa.Table:
    rng = np.random.default_rng(seed)
    seconds = np.sort(rng.uniform(0, 3 * 3600, n))
    return pa.table({
        "track_id": pa.array(rng.integers(1, 7, n), pa.int64()),
        "line_id": rng.choice(["main", "side"], n).tolist(),
        "direction": rng.choice(["in", "out"], n).tolist(),
        "frame": pa.array(np.arange(n) * 3, pa.int64()),
        "ts": pa.array(seconds),
        "class": pa.array(rng.integers(-1, 4, n), pa.int64()),
    })  # fmt: skip


@pytest.fixture
def flows_db(db: Database) -> Database:
    """Two cameras' videos with 400 crossings each over 3 hours, and reviews dropping or re-classing some."""
    for k, camera in enumerate(("c1", "c2")):
        video = make_video(f"{camera}.mp4", camera_id=camera)
        summary, points = make_result(6, 5)
        db.run(results.write_video_result, video, summary, points, {"line_crossings": _crossings(400, k)}, 1)
    with db.transaction() as connection:
        connection.execute(sa.text("""
            INSERT INTO crossing_reviews
            SELECT c.video_id, c.track_id, c.line_id, c.frame, t.first_frame, t.last_frame,
                   CASE WHEN c.frame % 9 = 0 THEN 'not_vehicle' ELSE 'reclass' END, 'bus', 'tester', :now
            FROM line_crossings AS c JOIN tracks AS t USING (video_id, track_id)
            WHERE c.frame % 9 = 0 OR c.frame % 7 = 0"""), {"now": utc_now()})  # fmt: skip
    return db


def _rows(db: Database, sql: str, **params) -> list[tuple]:
    with db.transaction() as connection:
        return [tuple(r) for r in connection.execute(sa.text(sql + " ORDER BY ALL"), params).all()]


@pytest.mark.parametrize("minutes", [15, 60])
@pytest.mark.parametrize(
    "start, end",
    [
        (T0 + timedelta(minutes=30), T0 + timedelta(minutes=90)),  # on boundaries
        (T0 + timedelta(minutes=31, seconds=7), T0 + timedelta(minutes=97, seconds=13)),  # inside intervals
        (None, T0 + timedelta(minutes=100)),
        (T0 + timedelta(minutes=100), None),
        (None, None),
        (T0 + timedelta(days=1), None),  # after everything
    ],
)
def test_flows_in_is_flows_filtered_on_interval_start(flows_db: Database, minutes, start, end) -> None:
    params = {"m": minutes, "t0": start, "t1": end}
    bounded = _rows(flows_db, "SELECT * FROM flows_in(to_minutes(CAST(:m AS BIGINT)), :t0, :t1)", **params)
    filtered = _rows(
        flows_db,
        "SELECT * FROM flows(to_minutes(CAST(:m AS BIGINT))) WHERE (CAST(:t0 AS TIMESTAMP) IS NULL OR "
        "interval_start >= :t0) AND (CAST(:t1 AS TIMESTAMP) IS NULL OR interval_start < :t1)",
        **params,
    )
    assert bounded == filtered
    if start is None or start < T0 + timedelta(hours=3):
        assert bounded  # the comparison is not between two empty results
    everything = _rows(flows_db, "SELECT * FROM flows(to_minutes(CAST(:m AS BIGINT)))", m=minutes)
    assert sum(r[-1] for r in everything) < 800  # the reviews' not_vehicle rows are left out of both
    assert any(r[3] == "bus" for r in everything)
