"""write_video_result: one transaction a video, replacement without duplicates, nothing left by a failure."""

from __future__ import annotations

from datetime import datetime, timedelta

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import sqlalchemy as sa
from store_builders import RECORDED_AT, count, make_events, make_result, make_video

from app.store import Database, manifest, results
from app.store.schema import line_crossings, track_points, tracks, zone_visits

PER_VIDEO = ("tracks", "track_points", "line_crossings", "zone_visits", "movements")


def _counts(db: Database, video_id: int) -> dict[str, int]:
    return {t: count(db, f"SELECT count(*) FROM {t} WHERE video_id = :v", v=video_id) for t in PER_VIDEO}


def test_rows_land_with_absolute_times_and_class_names(db: Database) -> None:
    video = make_video()
    summary, points = make_result(n_tracks=5, points_per_track=4)
    db.run(results.write_video_result, video, summary, points, make_events(), run_id=1)
    assert _counts(db, video.video_id) == {
        "tracks": 5,
        "track_points": 20,
        "line_crossings": 2,
        "zone_visits": 1,
        "movements": 1,
    }
    with db.transaction() as c:
        rows = c.execute(sa.select(tracks).order_by(tracks.c.track_id)).mappings().all()
        point = (
            c.execute(sa.select(track_points).where(track_points.c.track_id == 3, track_points.c.frame == 4))
            .mappings()
            .one()
        )
        visit = c.execute(sa.select(zone_visits)).mappings().one()
    # classes k % 5 - 1: -1 is 'unknown', then car, bus, truck, van
    assert [r["class"] for r in rows] == ["unknown", "car", "bus", "truck", "van"]
    assert rows[2]["first_ts"] == RECORDED_AT + timedelta(seconds=0.2)
    assert point["ts"] == RECORDED_AT + timedelta(seconds=0.4)
    assert point["class"] == "bus"
    i = np.flatnonzero((points.track_id == 3) & (points.frame == 4))[0]
    assert point["x1"] == pytest.approx(float(points.xyxy[i, 0]))
    assert (visit["truncated"], visit["exit_ts"], visit["dwell_s"]) == (True, None, 3.5)


def test_rewrite_replaces_rows_without_duplicates(db: Database) -> None:
    video, neighbour = make_video("a.mp4"), make_video("b.mp4")
    summary, points = make_result(6, 5)
    db.run(results.write_video_result, neighbour, summary, points, make_events(), 1)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)  # a rerun with the same result
    assert _counts(db, video.video_id) == {
        "tracks": 6,
        "track_points": 30,
        "line_crossings": 2,
        "zone_visits": 1,
        "movements": 1,
    }
    smaller_summary, smaller_points = make_result(2, 3)
    crossings_only = {"line_crossings": make_events()["line_crossings"]}
    db.run(results.write_video_result, video, smaller_summary, smaller_points, crossings_only, 2)
    assert _counts(db, video.video_id) == {
        "tracks": 2,
        "track_points": 6,
        "line_crossings": 2,
        "zone_visits": 0,
        "movements": 0,
    }
    assert _counts(db, neighbour.video_id)["track_points"] == 30
    assert count(db, "SELECT count(*) FROM videos") == 2
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "done"


def test_failure_mid_write_leaves_the_previous_result_intact(db: Database, monkeypatch) -> None:
    video = make_video()
    summary, points = make_result(4, 5)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)
    before = _counts(db, video.video_id)
    real = results.bulk_insert

    def failing(connection, table, data, video_id):
        if table.name == "line_crossings":  # after tracks and points went in
            assert count_in(connection, "track_points") == len(new_points)
            raise RuntimeError("disk full")
        return real(connection, table, data, video_id)

    def count_in(connection, table):
        return connection.execute(sa.text(f"SELECT count(*) FROM {table} WHERE video_id = {video.video_id}")).scalar()

    new_summary, new_points = make_result(9, 9, seed=1)
    monkeypatch.setattr(results, "bulk_insert", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        db.run(results.write_video_result, video, new_summary, new_points, make_events(), 2)
    assert _counts(db, video.video_id) == before
    with db.transaction() as c:
        assert c.execute(sa.text("SELECT run_id FROM videos")).scalar() == 1


def test_failure_on_a_new_video_leaves_nothing(db: Database) -> None:
    video = make_video()
    summary, points = make_result(4, 5)
    events = make_events()
    bad = events["line_crossings"].append_column("speed", pa.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="unexpected columns \\['speed'\\]"):
        db.run(results.write_video_result, video, summary, points, {**events, "line_crossings": bad}, 1)
    # a type error inside the database, after the tracks were loaded
    wrong_type = events["zone_visits"].set_column(4, "dwell_s", pa.array(["long"]))
    with pytest.raises(sa.exc.DBAPIError):
        db.run(results.write_video_result, video, summary, points, {**events, "zone_visits": wrong_type}, 1)
    assert _counts(db, video.video_id) == dict.fromkeys(PER_VIDEO, 0)
    assert db.run(manifest.lookup_video, video.sha256) is None


def test_events_may_carry_seconds_and_class_ids(db: Database) -> None:
    video = make_video()
    summary, points = make_result(2, 2)
    crossings = pa.table(
        {
            "video_id": pa.array([video.video_id], pa.int64()),
            "track_id": pa.array([1], pa.int64()),
            "line_id": ["main_road"],
            "direction": ["northbound"],
            "frame": pa.array([15], pa.int64()),
            "ts": [1.5],
            "class": pa.array([2], pa.int64()),
        }
    )
    db.run(results.write_video_result, video, summary, points, {"line_crossings": crossings}, 1)
    with db.transaction() as c:
        row = c.execute(sa.select(line_crossings)).mappings().one()
    assert row["ts"] == RECORDED_AT + timedelta(seconds=1.5)
    assert row["class"] == "truck"
    other = crossings.set_column(0, "video_id", pa.array([1], pa.int64()))
    with pytest.raises(ValueError, match="another video"):
        db.run(results.write_video_result, video, summary, points, {"line_crossings": other}, 1)
    with pytest.raises(ValueError, match="unknown event tables"):
        db.run(results.write_video_result, video, summary, points, {"crossings": crossings}, 1)


def test_empty_result_is_a_done_video_without_rows(db: Database) -> None:
    video = make_video()
    summary, points = make_result(0, 0)
    db.run(results.write_video_result, video, summary, points, {}, 1)
    assert db.run(manifest.lookup_video, video.sha256)["status"] == "done"
    assert _counts(db, video.video_id) == dict.fromkeys(PER_VIDEO, 0)


def test_track_points_read_back_as_written(db: Database) -> None:
    video = make_video()
    summary, points = make_result(7, 6)
    db.run(results.write_video_result, video, summary, points, {}, 1)
    back = db.run(results.read_track_points, video.video_id)
    np.testing.assert_array_equal(back.track_id, points.track_id)
    np.testing.assert_array_equal(back.frame, points.frame)
    np.testing.assert_allclose(back.t_seconds, points.t_seconds, atol=1e-6)
    np.testing.assert_array_equal(back.xyxy, points.xyxy)
    np.testing.assert_array_equal(back.conf, points.conf)
    np.testing.assert_array_equal(back.cls, points.cls)


def test_write_events_replaces_only_events(db: Database) -> None:
    video = make_video()
    summary, points = make_result(3, 3)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)
    db.run(
        results.write_events, video.video_id, {"line_crossings": make_events(seconds=(1.0, 2.0, 3.0))["line_crossings"]}
    )
    assert _counts(db, video.video_id) == {
        "tracks": 3,
        "track_points": 9,
        "line_crossings": 3,
        "zone_visits": 0,
        "movements": 0,
    }


def test_tracks_per_class_sample_and_user_sql(db: Database) -> None:
    a, b = make_video("a.mp4"), make_video("b.mp4", camera_id="c011")
    db.run(results.write_video_result, a, *make_result(10, 2), {}, 1)
    db.run(results.write_video_result, b, *make_result(3, 2), {}, 1)
    with db.transaction() as c:
        rows = (
            c.execute(
                sa.text(
                    "SELECT v.camera_id, v.video_id, v.path, t.class, count(*) AS tracks "
                    "FROM tracks t JOIN videos v USING (video_id) GROUP BY ALL ORDER BY ALL"
                )
            )
            .mappings()
            .all()
        )
    per_video = {(r["camera_id"], r["class"]): r["tracks"] for r in rows}
    # classes k % 5 - 1 for k in 0..9: two of each, unknown included
    assert per_video == {
        ("c010", "car"): 2,
        ("c010", "bus"): 2,
        ("c010", "truck"): 2,
        ("c010", "van"): 2,
        ("c010", "unknown"): 2,
        ("c011", "car"): 1,
        ("c011", "bus"): 1,
        ("c011", "unknown"): 1,
    }
    # the same question the way an engineer types it
    with db.transaction() as c:
        rows_sql = c.execute(
            sa.text(
                "SELECT v.path, t.class, count(*) AS n FROM tracks t JOIN videos v USING (video_id) "
                "WHERE t.class = 'car' GROUP BY ALL ORDER BY v.path"
            )
        ).all()
    assert [tuple(r) for r in rows_sql] == [(str(a.path), "car", 2), (str(b.path), "car", 1)]


def test_flows_15min_groups_crossings_by_camera_line_direction_class_and_quarter(db: Database) -> None:
    a = make_video("a.mp4", recorded_at=datetime(2024, 5, 6, 7, 10))
    b = make_video("b.mp4", camera_id="c011", recorded_at=datetime(2024, 5, 6, 7, 10))
    summary, points = make_result(1, 1)

    def crossings(specs):  # (seconds after 07:10, direction, class)
        return pa.table(
            {
                "track_id": pa.array(range(len(specs)), pa.int64()),
                "line_id": ["main_road"] * len(specs),
                "direction": [d for _, d, _ in specs],
                "frame": pa.array([0] * len(specs), pa.int64()),
                "ts": [float(s) for s, _, _ in specs],
                "class": [c for _, _, c in specs],
            }
        )

    # 07:10:00 and 07:14:59 fall in 07:00-07:15, 07:15:00 and 07:29:00 in 07:15-07:30
    db.run(
        results.write_video_result,
        a,
        summary,
        points,
        {
            "line_crossings": crossings(
                [
                    (0, "south", "car"),
                    (299, "south", "car"),
                    (300, "south", "car"),
                    (1140, "south", "bus"),
                    (60, "north", "car"),
                ]
            )
        },
        1,
    )
    db.run(results.write_video_result, b, summary, points, {"line_crossings": crossings([(0, "south", "car")])}, 1)
    with db.transaction() as c:
        rows = c.execute(sa.text("SELECT * FROM flows_15min ORDER BY ALL")).all()
        hourly = c.execute(
            sa.text("SELECT sum(vehicles) FROM flows(INTERVAL 1 HOUR) WHERE camera_id = 'c010'")
        ).scalar()
    q1, q2 = datetime(2024, 5, 6, 7, 0), datetime(2024, 5, 6, 7, 15)
    assert [tuple(r) for r in rows] == [
        ("c010", "main_road", "north", "car", q1, 1),
        ("c010", "main_road", "south", "bus", q2, 1),
        ("c010", "main_road", "south", "car", q1, 2),
        ("c010", "main_road", "south", "car", q2, 1),
        ("c011", "main_road", "south", "car", q1, 1),
    ]
    assert hourly == 5


def _shard_parts(path, tables: dict[str, pa.Table], rows_per_part: int) -> dict[str, str]:
    """Write ``tables`` as Parquet files of ``rows_per_part`` rows a row group, as a result shard holds them."""
    for name, table in tables.items():
        pq.write_table(table, path / f"{name}.parquet", row_group_size=rows_per_part)
    return {name: str(path / f"{name}.parquet") for name in tables}


def _row_groups(path: str, live: list[int]):
    """The row groups of one Parquet file, read as they are asked for; ``live`` gets the Arrow memory in use
    each time the next one is asked for."""
    parquet = pq.ParquetFile(path)
    for group in range(parquet.num_row_groups):
        live.append(pa.total_allocated_bytes())
        yield parquet.read_row_group(group)


def test_a_shard_lands_one_part_in_memory_at_a_time(db: Database, tmp_path) -> None:
    video = make_video()
    summary, points = make_result(n_tracks=400, points_per_track=250)
    files = _shard_parts(tmp_path, results.result_tables(video, summary, points, {}), rows_per_part=5_000)
    part_bytes = pq.ParquetFile(files["track_points"]).read_row_group(0).nbytes
    before = pa.total_allocated_bytes()
    live: list[int] = []
    data = {"tracks": pq.read_table(files["tracks"]), "track_points": _row_groups(files["track_points"], live)}
    db.run(results.write_video_tables, video, data, 1)
    assert len(live) == 20
    # the parts already loaded are freed while the transaction goes on, not kept until it commits (DuckDB reads
    # a few ahead)
    assert max(live) - before < 6 * part_bytes
    with db.transaction() as c:
        stored = pa.Table.from_pylist(
            [dict(r) for r in c.execute(sa.select(track_points).order_by("track_id", "frame")).mappings()]
        )
    assert stored.num_rows == len(points)
    assert stored["frame"].to_pylist() == pq.read_table(files["track_points"])["frame"].to_pylist()


def test_a_part_of_another_video_leaves_the_previous_result_intact(db: Database, tmp_path) -> None:
    video = make_video()
    summary, points = make_result(4, 5)
    db.run(results.write_video_result, video, summary, points, make_events(), 1)
    before = _counts(db, video.video_id)
    new = results.result_tables(video, *make_result(9, 9, seed=1), {})
    foreign = new["track_points"].slice(0, 3).set_column(0, "video_id", pa.array([1, 1, 1], pa.int64()))
    parts = [new["track_points"].slice(3), foreign]
    with pytest.raises(ValueError, match="track_points rows belong to another video"):
        db.run(results.write_video_tables, video, {"tracks": new["tracks"], "track_points": iter(parts)}, 2)
    assert _counts(db, video.video_id) == before
    assert count(db, "SELECT count(*) FROM track_points WHERE video_id = 1") == 0


def test_a_load_runs_under_a_small_duckdb_memory_limit_and_puts_the_old_one_back(db: Database) -> None:
    """DuckDB caches the blocks a load writes up to its memory limit (80 % of the RAM): a day-long video's points
    grew the landing by ~30 bytes each. The limit is lowered for the load only."""
    video = make_video()
    summary, points = make_result(40, 50)
    tables = results.result_tables(video, summary, points, {})
    during: list[str] = []

    def parts(raw):
        yield tables["track_points"].slice(0, 10)  # taken before the load starts
        other = raw.duplicate()  # a second connection to the loading one's DuckDB instance, mid-load
        during.append(other.execute("SELECT current_setting('memory_limit')").fetchone()[0])
        other.close()
        yield tables["track_points"].slice(10)

    with db.transaction() as connection:
        raw = connection.connection.driver_connection
        before = connection.exec_driver_sql("SELECT current_setting('memory_limit')").scalar()
        results.write_video_tables(connection, video, {"tracks": tables["tracks"], "track_points": parts(raw)}, 1)
        after = connection.exec_driver_sql("SELECT current_setting('memory_limit')").scalar()
        threads = int(connection.exec_driver_sql("SELECT current_setting('threads')").scalar())
    limit_mb = max(results.LOAD_MEMORY_MIN_MB, results.LOAD_MEMORY_PER_THREAD_MB * threads)
    assert limit_mb == (32 if threads <= 4 else 8 * threads)
    assert during == [f"{limit_mb * 1e6 / 2**20:.1f} MiB"] and after == before != during[0]  # as DuckDB prints it
    assert _counts(db, video.video_id)["track_points"] == len(points)
