"""Two hashes: a changed camera file or analytics setting re-analyses stored tracks (never detects), a changed
tracker setting re-detects; speeds reach the tables; analyze falls back to the camera file's frame size; the
van note and two-wheeler classes."""

from __future__ import annotations

import shutil
import socket
import subprocess
from datetime import datetime
from pathlib import Path

import duckdb
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

import app.job.reanalysis
import app.job.video_pipeline
import app.job.worker
from app.cli import main
from app.detect.classmap import COCO_NAMES, ClassMap
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

EVENTS = ("line_crossings", "zone_visits", "movements", "track_speeds")
TRACKING = ("tracks", "track_points")


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    """Three 8 s clips of one calibrated camera, their detections, and its camera file."""
    root = tmp_path_factory.mktemp("archive")
    dets = root / "dets"
    for hour, seed in ((8, 11), (9, 12), (10, 13)):
        files = render_scene(
            SceneSpec(duration_s=8, seed=seed, arrivals_per_min=90),
            root / f"render{seed}",
            camera="cam1",
            start=datetime(2026, 3, 2, hour),
        )
        (root / "videos").mkdir(exist_ok=True)
        shutil.copy(files.video, root / "videos" / files.video.name)
        noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.0, jitter_px=1.0, seed=seed)
    zones = root / "zones"
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam1.yaml")
    return root / "videos", dets, zones


def run(db: Path, archive, zones: Path | None = None, *extra: str):
    videos, dets, default_zones = archive
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones or default_zones), "--detections", str(dets)]
    return CliRunner().invoke(main, [*args, "--quiet", *extra])


def snapshot(db: Path, tables: tuple[str, ...]) -> dict[str, list[tuple]]:
    with duckdb.connect(str(db), read_only=True) as con:
        return {t: con.sql(f"SELECT * FROM {t} ORDER BY ALL").fetchall() for t in tables}


def row_index(db: Path, table: str, column: str) -> int:
    """Where ``column`` is in the rows of :func:`snapshot` (``SELECT *``) of ``table``."""
    with duckdb.connect(str(db), read_only=True) as con:
        return con.sql(f"SELECT * FROM {table} LIMIT 0").columns.index(column)


def moved_line(zones: Path, tmp_path: Path, dx: float) -> Path:
    camera = yaml.safe_load((zones / "cam1.yaml").read_text())
    for point in camera["lines"][0]["points"]:
        point[0] += dx
    out = tmp_path / f"zones{dx:+g}"
    out.mkdir()
    (out / "cam1.yaml").write_text(yaml.safe_dump(camera))
    return out


def test_changed_count_line_reanalyses_from_stored_tracks(tmp_path, archive, monkeypatch):
    db = tmp_path / "t.duckdb"
    first = run(db, archive)
    assert first.exit_code == 0 and first.output.count(" done ") == 3, first.output
    tracks_before = snapshot(db, TRACKING)
    speeds = snapshot(db, ("line_crossings",))["line_crossings"]
    speed, dropped = row_index(db, "line_crossings", "speed_kmh"), row_index(db, "line_crossings", "dropped_speed_kmh")
    assert speeds and all(row[speed] is not None and 5 < row[speed] < 60 for row in speeds)  # km/h at the line
    assert all(row[dropped] is None for row in speeds)

    def no_detection(*args, **kwargs):
        raise AssertionError("the detector ran for a re-analysed video")

    monkeypatch.setattr(app.job.video_pipeline, "analyse_video", no_detection)
    monkeypatch.setattr(app.job.worker, "analyse_video", no_detection)
    new_zones = moved_line(archive[2], tmp_path, 40.0)
    second = run(db, archive, new_zones)
    assert second.exit_code == 0, second.output
    assert second.output.count("re-analysed") == 4 and "3 re-analysed" in second.output  # 3 rows + the summary
    assert snapshot(db, TRACKING) == tracks_before
    third = run(db, archive, new_zones)
    assert third.output.count(" skipped ") == 3, third.output
    monkeypatch.undo()

    fresh = tmp_path / "fresh.duckdb"
    assert run(fresh, archive, new_zones).exit_code == 0
    assert snapshot(db, EVENTS) == snapshot(fresh, EVENTS)
    with duckdb.connect(str(db), read_only=True) as con:
        hashes = con.sql("SELECT DISTINCT analytics_hash FROM videos").fetchall()
        calibrated = con.sql("SELECT n_points, max_error_m < 0.02 FROM calibrations").fetchall()
        ground = con.execute("SELECT count(*), count(ground_x_m) FROM track_ground_points").fetchone()
        stats = con.execute(
            "SELECT sum(vehicles), min(p15_speed_kmh) <= max(p85_speed_kmh) FROM speed_stats"
        ).fetchone()
    assert len(hashes) == 1 and calibrated == [(6, True)]
    assert ground[0] == len(tracks_before["track_points"]) == ground[1]
    assert stats[0] == len(snapshot(db, ("line_crossings",))["line_crossings"]) and stats[1]


def test_tracker_change_redetects_and_unread_settings_change_nothing(tmp_path, archive):
    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    job = tmp_path / "job.toml"
    job.write_text("[analytics]\nflow_interval_min = 60\n")
    unread = run(db, archive, None, "--job", str(job))
    assert unread.output.count(" skipped ") == 3, unread.output
    job.write_text("[analytics]\nmin_crossing_distance_px = 6.0\n")
    analytics = run(db, archive, None, "--job", str(job))
    assert analytics.output.count("re-analysed") == 4, analytics.output
    redetect = run(db, archive, None, "--kf", "xyah")
    assert redetect.exit_code == 0 and redetect.output.count(" done ") == 3, redetect.output


def test_analyze_uses_the_camera_files_frame_size_for_imported_tracks(tmp_path, archive):
    videos, dets, zones = archive
    tracks = tmp_path / "tracks.txt"
    # A track moving right across the count line (x = 320 of 640) at 10 fps, 1 m per frame near lane 2.
    rows = [f"{f},1,{200 + 12 * f},200,40,34,1,0,-1,-1" for f in range(1, 25)]
    tracks.write_text("\n".join(rows) + "\n")
    db = tmp_path / "t.duckdb"
    imported = CliRunner().invoke(
        main,
        [
            "db",
            "import-tracks",
            str(tracks),
            "--camera",
            "cam1",
            "--fps",
            "10",
            "--start",
            "2026-03-02T08:00",
            "--db",
            str(db),
        ],
    )
    assert imported.exit_code == 0, imported.output
    with duckdb.connect(str(db), read_only=True) as con:
        assert con.sql("SELECT width, height FROM videos").fetchall() == [(None, None)]
    analyzed = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(zones), "--quiet"])
    assert analyzed.exit_code == 0, analyzed.output
    with duckdb.connect(str(db), read_only=True) as con:
        crossings = con.sql("SELECT line_id, direction, speed_kmh FROM line_crossings").fetchall()
    assert [(c[0], c[1]) for c in crossings] == [("count_line", "eastbound")]
    assert crossings[0][2] > 0


def test_coco_without_van_mapping_gives_no_van_and_two_wheelers_are_kept_on_request():
    plain = ClassMap.vehicles(COCO_NAMES)
    assert not plain.maps_van and plain.to_output[COCO_NAMES.index("motorcycle")] == -1
    assert ClassMap.vehicles(COCO_NAMES, van_from="truck").maps_van
    both = ClassMap.vehicles(COCO_NAMES, extra=("motorcycle", "bicycle"))
    assert both.names[both.to_output[COCO_NAMES.index("motorcycle")]] == "motorcycle"
    assert both.names[both.to_output[COCO_NAMES.index("bicycle")]] == "bicycle"
    assert np.count_nonzero(both.kept) == 5


def test_process_says_once_that_van_counts_will_be_zero(tmp_path, archive, monkeypatch):
    monkeypatch.setattr(app.job.video_pipeline.DetectorSource, "maps_van", property(lambda self: False))
    result = run(tmp_path / "t.duckdb", archive)
    assert result.exit_code == 0
    assert result.output.count("van counts will be zero") == 1


def test_reanalysed_rows_equal_a_fresh_run_at_a_frame_rate_of_no_whole_microseconds(tmp_path):
    """At 29.97 fps a frame time (18 / 29.97 s) is no whole microsecond; the store keeps microseconds, so a fresh
    run computes its events from the times the store keeps, as a re-analysis does: the same rows to the bit."""
    files = render_scene(
        SceneSpec(duration_s=5, seed=21, fps=29.97, arrivals_per_min=120),
        tmp_path / "render",
        camera="cam1",
        start=datetime(2026, 3, 2, 8),
    )
    videos, dets, zones = tmp_path / "videos", tmp_path / "dets", tmp_path / "zones"
    videos.mkdir()
    zones.mkdir()
    shutil.copy(files.video, videos / files.video.name)
    shutil.copy(files.zones, zones / "cam1.yaml")
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.0, jitter_px=1.0, seed=21)
    archive = (videos, dets, zones)
    db, fresh = tmp_path / "t.duckdb", tmp_path / "fresh.duckdb"
    assert run(db, archive).exit_code == 0
    new_zones = moved_line(zones, tmp_path, 30.0)
    second = run(db, archive, new_zones)
    assert "1 re-analysed" in second.output, second.output
    assert run(fresh, archive, new_zones).exit_code == 0
    reanalysed, computed = snapshot(db, EVENTS), snapshot(fresh, EVENTS)
    assert reanalysed["line_crossings"] and reanalysed["zone_visits"]
    assert reanalysed == computed


def test_a_reanalysis_in_parts_of_a_few_tracks_stores_what_one_pass_stores(tmp_path, archive, monkeypatch):
    """A day-long video's points are read a part of whole tracks at a time; the events are the same rows."""
    import app.job.reanalysis as reanalysis
    from app.store.database import Database
    from app.store.results import iter_track_points

    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    shutil.copy(db, tmp_path / "whole.duckdb")
    new_zones = moved_line(archive[2], tmp_path, 40.0)
    with Database(db).transaction() as connection:
        video_id = connection.exec_driver_sql("SELECT min(video_id) FROM videos").scalar()
        parts = list(iter_track_points(connection, video_id, 40))
        whole = list(iter_track_points(connection, video_id, 10**9))
    assert len(parts) > 3 and len(whole) == 1
    assert all(len(part) <= 40 or len(set(part.track_id)) == 1 for part in parts)  # or one track of more
    assert np.array_equal(np.concatenate([part.track_id for part in parts]), whole[0].track_id)
    assert not set(parts[0].track_id) & set(parts[1].track_id)  # whole tracks

    monkeypatch.setattr(reanalysis, "POINTS_PER_PART", 40)
    assert run(db, archive, new_zones).output.count("re-analysed") == 4
    monkeypatch.undo()
    assert run(tmp_path / "whole.duckdb", archive, new_zones).output.count("re-analysed") == 4
    in_parts = snapshot(db, EVENTS)
    assert in_parts["line_crossings"] and in_parts == snapshot(tmp_path / "whole.duckdb", EVENTS)


def test_a_camera_without_its_camera_file_keeps_its_stored_counts(tmp_path, archive):
    """A run or an analyze given no camera file for a counted camera (no --zones, or a folder without it) keeps
    that camera's stored events and says why, instead of replacing its counts with none; a camera file without
    lines and polygons is how to clear them."""
    videos, dets, zones = archive
    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    counted = snapshot(db, EVENTS)
    assert counted["line_crossings"]

    bare = CliRunner().invoke(main, ["process", str(videos), "--db", str(db), "--detections", str(dets)])
    assert bare.exit_code == 0 and "3 skipped" in bare.output, bare.output
    assert "no camera file for camera 'cam1' (no --zones folder given), so its stored counts are kept" in bare.output
    empty = tmp_path / "other_zones"
    empty.mkdir()
    analyzed = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(empty), "--quiet"])
    assert analyzed.exit_code == 0 and "0 video(s) re-analysed, 3 skipped" in analyzed.output, analyzed.output
    unknown = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(zones), "--camera", "cam9"])
    assert unknown.exit_code == 2 and "--camera: unknown camera 'cam9' (the database has cam1)" in unknown.output
    assert f"no camera file for camera 'cam1' {empty / 'cam1.yaml'}, so its stored counts are kept" in analyzed.output
    assert snapshot(db, EVENTS) == counted

    camera = yaml.safe_load((zones / "cam1.yaml").read_text())
    (empty / "cam1.yaml").write_text(yaml.safe_dump({k: camera[k] for k in ("camera", "frame_size")}))
    cleared = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(empty), "--quiet"])
    assert cleared.exit_code == 0 and "3 video(s) re-analysed" in cleared.output, cleared.output
    assert not any(snapshot(db, EVENTS).values())


def test_an_analyze_stopped_part_way_says_what_it_left(tmp_path, archive, monkeypatch):
    """Ctrl-C between two videos' transactions leaves the first one's new events and the rest's old ones: the
    one line says so, and that a second analyze finishes it."""
    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    new_zones = moved_line(archive[2], tmp_path, 40.0)
    real = app.job.reanalysis.reanalyse_video
    calls = []

    def stopped_at_the_second(*args, **kwargs):
        calls.append(args)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(app.job.reanalysis, "reanalyse_video", stopped_at_the_second)
    stopped = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert stopped.exit_code == 130, stopped.output
    assert stopped.stderr.startswith("interrupted: 1 of 3 video(s) re-analysed; cam1_20260302T090000"), stopped.stderr
    assert stopped.stderr.rstrip().endswith("run analyze again to finish") and "the counts mix" in stopped.stderr
    calls.clear()
    calls.append("so that the next call, the first video's, is the second")
    first = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert first.stderr.startswith("interrupted: 0 of 3 video(s) re-analysed; cam1_20260302T080000"), first.stderr
    assert "the counts mix" not in first.stderr  # nothing new was written: nothing is mixed (beyond before)
    monkeypatch.undo()
    finished = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert finished.exit_code == 0, finished.output
    fresh = tmp_path / "fresh.duckdb"
    assert run(fresh, archive, new_zones).exit_code == 0
    assert snapshot(db, EVENTS) == snapshot(fresh, EVENTS)


def test_a_re_detect_says_which_reviews_and_labels_it_left_behind(tmp_path, archive):
    """Another sampling rate re-detects: the person's decisions belong to the tracks they were made on, which are
    gone, so the run says how many no longer apply; a skip or an identical rerun (--force) says nothing."""
    from app.store import Database, labels, reviews

    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    store = Database(db)
    with duckdb.connect(str(db), read_only=True) as con:
        video_id, track_id, line_id, frame, first, last = con.execute(
            "SELECT c.video_id, c.track_id, c.line_id, c.frame, t.first_frame, t.last_frame FROM line_crossings c "
            "JOIN tracks t USING (video_id, track_id) ORDER BY ALL LIMIT 1"
        ).fetchone()
        path = con.execute("SELECT path FROM videos WHERE video_id = ?", [video_id]).fetchone()[0]
    now = datetime(2026, 3, 3)
    store.run(reviews.set_review, (video_id, track_id, line_id, frame), (first, last), "reclass", "bus", "me", now)
    store.run(labels.set_label, video_id, track_id + 1, "van", "me", now)  # and the re-class labelled its track

    rerun = run(db, archive, None, "--force")
    assert rerun.exit_code == 0 and "no longer apply" not in rerun.stderr, rerun.stderr
    assert "detected again" not in rerun.stderr  # asked for
    other_rate = run(db, archive, None, "--sample-fps", "2")  # the clips are 5 fps
    assert other_rate.exit_code == 0, other_rate.output
    why = 'tracking settings differ from those it was stored with (video.sample_fps: "native" -> 2.0)'
    assert f"{path}: detected again: {why}" in other_rate.stderr.splitlines(), other_rate.stderr
    notes = [line for line in other_rate.stderr.splitlines() if "no longer apply" in line]
    assert notes == [
        f"note: {path}: detected and tracked again, so 1 crossing review(s) and 2 label(s) made on its earlier "
        "tracks no longer apply (its tracks are new); review or label it again in `traffic-job ui`"
    ]
    skipped = run(db, archive, None, "--sample-fps", "2")
    assert " skipped " in skipped.output and "no longer apply" not in skipped.stderr
    tracker = run(db, archive, None, "--sample-fps", "2", "--conf", "0.6")
    changed = "tracking settings differ from those it was stored with (tracker.min_conf: 0.5 -> 0.6)"
    assert f"{path}: detected again: {changed}" in tracker.stderr.splitlines(), tracker.stderr


def test_analyze_names_the_videos_a_running_process_holds(tmp_path, archive, monkeypatch):
    """A video a run is detecting again keeps the events of the camera files that run read; analyze left it out
    without a word ("2 video(s) re-analysed"), and one claimed between its list and its transaction was
    reported re-analysed with no counts."""
    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    with duckdb.connect(str(db)) as con:
        held = con.execute("SELECT video_id FROM videos ORDER BY path LIMIT 1").fetchall()[0][0]
        con.execute(
            "UPDATE videos SET status = 'processing', owner_pid = 4242, owner_host = 'nightly' WHERE video_id = ?",
            [held],
        )
    new_zones = moved_line(archive[2], tmp_path, 40.0)
    real = app.job.reanalysis.reanalyse_video

    def claimed_meanwhile(db_, video_id, *args, **kwargs):
        if video_id != held and not claimed:
            claimed.append(video_id)
            with duckdb.connect(str(db)) as con:
                con.execute("UPDATE videos SET status = 'processing', run_id = 7 WHERE video_id = ?", [video_id])
        return real(db_, video_id, *args, **kwargs)

    claimed: list[int] = []
    monkeypatch.setattr(app.job.reanalysis, "reanalyse_video", claimed_meanwhile)
    result = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "1 video(s) re-analysed, 2 skipped" in result.output, result.output
    assert "skipped: being processed by run 1 (pid 4242 on nightly), which stores its events with the camera" in (
        result.output
    )
    assert "skipped: being processed by run 7" in result.output
    monkeypatch.undo()
    dead = subprocess.Popen(["true"])  # a pid that no longer runs
    dead.wait()
    with duckdb.connect(str(db)) as con:
        con.execute(
            "UPDATE videos SET owner_pid = ?, owner_host = ? WHERE video_id = ?", [dead.pid, socket.gethostname(), held]
        )
    again = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert f"skipped: claimed by run 1 (pid {dead.pid} on {socket.gethostname()}), which ended without storing it" in (
        again.output
    )
