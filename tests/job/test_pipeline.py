"""The job end to end on a synthetic clip with exact ground truth: detections from the truth plus noise."""

from __future__ import annotations

import json
import shutil
from datetime import datetime
from pathlib import Path

import duckdb
import pytest
import yaml
from click.testing import CliRunner

from app.cli import main
from app.common.files import file_sha256
from app.common.motfile import read_mot, rows_from_points
from app.evaluate.mot import evaluate_sequence
from app.job.demo import count_error, movement_error
from app.store import queries, results
from app.store.database import Database
from app.values import video_id_for
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

TABLES = ("cameras", "videos", "tracks", "track_points", "zones", "line_crossings", "zone_visits", "movements")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("scene")
    files = render_scene(
        SceneSpec(duration_s=20, seed=7), root / "videos", camera="cam1", start=datetime(2026, 3, 2, 8)
    )
    dets = root / "dets"
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.1, jitter_px=2.0, seed=1)
    zones = root / "zones"
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam1.yaml")
    return files, dets, zones


def _process(db: Path, scene, *extra: str):
    files, dets, zones = scene
    args = ["process", str(files.video.parent), "--db", str(db), "--zones", str(zones), "--detections", str(dets)]
    return CliRunner().invoke(main, [*args, "--quiet", *extra])


def _snapshot(db: Path) -> dict[str, list[tuple]]:
    with duckdb.connect(str(db), read_only=True) as con:
        return {t: con.sql(f"SELECT * FROM {t} ORDER BY ALL").fetchall() for t in TABLES}


def test_process_stores_tracks_that_score_well_and_rerun_changes_nothing(tmp_path, scene):
    files, _, _ = scene
    db = tmp_path / "t.duckdb"
    result = _process(db, scene)
    assert result.exit_code == 0, result.output
    first = _snapshot(db)
    assert len(first["videos"]) == 1 and len(first["tracks"]) > 10

    store = Database(db)
    video_id = video_id_for(file_sha256(files.video))
    points = store.run(results.read_track_points, video_id)
    pred = rows_from_points(points)
    scores = evaluate_sequence(read_mot(files.gt), pred)
    assert len(points) == len(pred)
    assert scores["MOTA"] > 0.7, scores

    truth = json.loads(files.truth.read_text())["line_counts"]
    assert count_error(truth, store.run(queries.line_counts, video_id)) < 0.25

    again = _process(db, scene)
    assert again.exit_code == 0 and "skipped" in again.output
    assert _snapshot(db) == first


def test_force_and_changed_config_replace_rows_without_duplicates(tmp_path, scene):
    db = tmp_path / "t.duckdb"
    assert _process(db, scene).exit_code == 0
    first = _snapshot(db)
    forced = _process(db, scene, "--force")
    assert forced.exit_code == 0 and "done" in forced.output
    after = _snapshot(db)
    for table in ("tracks", "track_points", "line_crossings", "zone_visits", "movements"):
        assert after[table] == first[table], table
    changed = _process(db, scene, "--kf", "xyah")
    assert changed.exit_code == 0 and "done" in changed.output
    with duckdb.connect(str(db), read_only=True) as con:
        assert con.execute("SELECT count(*) FROM videos").fetchone()[0] == 1
        dupes = "SELECT count(*) FROM (SELECT video_id, track_id FROM tracks GROUP BY ALL HAVING count(*) > 1)"
        assert con.execute(dupes).fetchone()[0] == 0


def test_unreadable_video_fails_alone_with_its_error_stored(tmp_path, scene):
    files, dets, zones = scene
    videos = tmp_path / "videos"
    shutil.copytree(files.video.parent, videos)
    broken = videos / "cam1_20260302T090000.avi"
    broken.write_bytes(b"this is not a video")
    (dets / f"{broken.stem}.txt").write_text("1,-1,10,10,20,20,0.9,0,-1,-1\n")
    db = tmp_path / "t.duckdb"
    result = CliRunner().invoke(
        main, ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    )
    assert result.exit_code == 1, result.output
    with duckdb.connect(str(db), read_only=True) as con:
        rows = dict(con.sql("SELECT path, status FROM videos").fetchall())
        assert rows[str(broken.resolve())] == "failed"
        assert rows[str((videos / files.video.name).resolve())] == "done"
        error = con.execute("SELECT error FROM videos WHERE status = 'failed'").fetchone()[0]
        assert broken.name in error
        broken_id = con.execute("SELECT video_id FROM videos WHERE status = 'failed'").fetchone()[0]
        assert con.execute(f"SELECT count(*) FROM track_points WHERE video_id = {broken_id}").fetchone()[0] == 0


def test_users_sql_on_the_file(tmp_path, scene):
    db = tmp_path / "t.duckdb"
    assert _process(db, scene).exit_code == 0
    with duckdb.connect(str(db), read_only=True) as con:
        per_class = con.sql(
            "SELECT v.camera_id, t.class, count(*) AS n FROM tracks t JOIN videos v USING (video_id) GROUP BY ALL"
        ).fetchall()
        assert {row[0] for row in per_class} == {"cam1"}
        assert {row[1] for row in per_class} <= {"car", "bus", "truck", "van"}
        first_ts = con.execute("SELECT min(ts) FROM track_points").fetchone()[0]
        assert first_ts >= datetime(2026, 3, 2, 8) and first_ts < datetime(2026, 3, 2, 8, 1)


def test_usage_errors_exit_2_and_write_nothing(tmp_path, scene):
    files, dets, _ = scene
    db = tmp_path / "t.duckdb"
    missing = CliRunner().invoke(main, ["process", str(tmp_path / "nope"), "--db", str(db), "--detections", str(dets)])
    assert missing.exit_code == 2 and "no such file" in missing.output
    no_detector = CliRunner().invoke(main, ["process", str(files.video), "--db", str(db)])
    assert no_detector.exit_code == 2 and "neither weights nor detections_dir" in no_detector.output
    bad_fps = CliRunner().invoke(main, ["process", str(files.video), "--db", str(db), "--sample-fps", "-3"])
    assert bad_fps.exit_code == 2
    assert not db.exists()


def test_perfect_detections_give_the_exact_ground_truth_counts_movements_and_dwell(tmp_path):
    """Ground-truth boxes through the whole job: line counts and the O-D matrix equal the generator's truth,
    and every dwell visit is found with its times (within the tracker's n_init start-up, one frame)."""
    files = render_scene(
        SceneSpec(duration_s=30, seed=1), tmp_path / "videos", camera="cam3", start=datetime(2026, 3, 2)
    )
    dets = tmp_path / "dets"
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.0, jitter_px=0.0)
    zones = tmp_path / "zones"
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam3.yaml")
    db = tmp_path / "t.duckdb"
    assert _process(db, (files, dets, zones)).exit_code == 0
    truth = json.loads(files.truth.read_text())
    store = Database(db)
    found = store.run(queries.line_counts, video_id_for(file_sha256(files.video)))
    assert count_error(truth["line_counts"], found) == 0.0
    with duckdb.connect(str(db), read_only=True) as con:
        od = con.execute("SELECT from_zone, to_zone, count(*) FROM movements GROUP BY ALL").fetchall()
        dwell = con.execute(
            "SELECT epoch(enter_ts - TIMESTAMP '2026-03-02'), dwell_s, truncated FROM zone_visits ORDER BY 1"
        ).fetchall()
    assert {(a, b): n for a, b, n in od} == {
        (a, b): n for a, row in truth["od_matrix"].items() for b, n in row.items() if n
    }
    movements = store.run(queries.movement_counts, video_id_for(file_sha256(files.video)))
    assert movement_error(truth["od_matrix"], movements) == 0.0 and sum(map(len, movements.values())) == len(od)
    dwell_zones = {p["id"] for p in yaml.safe_load(files.zones.read_text())["polygons"] if "dwell" in p["roles"]}
    expected = sorted(
        (v["enter_s"], v["dwell_s"], v["truncated"]) for v in truth["zone_visits"] if v["zone"] in dwell_zones
    )
    assert len(dwell) == len(expected)
    for (enter, dwell_s, truncated), (t_enter, t_dwell, t_truncated) in zip(dwell, expected):
        assert abs(enter - t_enter) <= 0.1 + 1e-6 and abs(dwell_s - t_dwell) <= 0.1 + 1e-6
        assert truncated == t_truncated


def test_movement_error_by_hand():
    truth = {"west": {"east": 10, "south": 0}, "east": {"west": 5}}
    found = {"west": {"east": 8, "west": 1}, "east": {"west": 5}}  # 2 missed, 1 false U-turn
    assert movement_error(truth, found) == 3 / 15
    assert movement_error({}, found) == 0.0
