"""Threads of one process share the file: DuckDB's optimistic concurrency conflicts are retried."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from store_builders import count, make_events, make_result, make_video

from app.store import Database, manifest, results


def test_parallel_writers_in_one_process(db: Database) -> None:
    summary, points = make_result(20, 10)
    records = [make_video(f"v{i}.mp4") for i in range(8)]

    def write(video):
        db.run(manifest.claim_video, video, 1, True, lambda pid, host: True)
        db.run(results.write_video_result, video, summary, points, make_events(), 1)

    with ThreadPoolExecutor(4) as pool:
        list(pool.map(write, records))
    assert count(db, "SELECT count(*) FROM videos WHERE status = 'done'") == 8
    assert count(db, "SELECT count(*) FROM track_points") == 8 * 200
    assert count(db, "SELECT count(*) FROM cameras") == 1
