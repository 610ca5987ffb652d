"""Bulk load through Arrow: a million track points in a few seconds (the rate is printed, never asserted)."""

from __future__ import annotations

import time

from store_builders import count, make_result, make_video

from app.store import Database, results


def test_a_million_points_load_in_one_transaction(db: Database, capsys) -> None:
    summary, points = make_result(n_tracks=2_000, points_per_track=500)
    assert len(points) == 1_000_000
    video = make_video()
    started = time.perf_counter()
    db.run(results.write_video_result, video, summary, points, {}, run_id=1)
    first = time.perf_counter() - started
    started = time.perf_counter()
    db.run(results.write_video_result, video, summary, points, {}, run_id=2)  # replace: delete 1M rows, load 1M rows
    again = time.perf_counter() - started
    assert count(db, "SELECT count(*) FROM track_points") == 1_000_000
    assert count(db, "SELECT count(DISTINCT track_id) FROM tracks") == 2_000
    with capsys.disabled():
        print(
            f"\n  bulk load: 1,000,000 track points in {first:.2f} s ({len(points) / first:,.0f} rows/s); "
            f"replacing them took {again:.2f} s ({len(points) / again:,.0f} rows/s)"
        )
