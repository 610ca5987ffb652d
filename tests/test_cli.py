"""The command line as a user types it: analyze after a zone change, reports, zones, import, render."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from datetime import datetime, timedelta

import cv2
import pytest
import yaml
from click.testing import CliRunner

from app.cli import _stage_split, main
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    files = render_scene(
        SceneSpec(duration_s=15, seed=3), root / "videos", camera="cam2", start=datetime(2026, 5, 4, 7)
    )
    dets = root / "dets"
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.0, jitter_px=0.0)
    zones = root / "zones"
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam2.yaml")
    db = root / "t.duckdb"
    args = ["process", str(files.video), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, [*args, "--json"])
    assert result.exit_code == 0, result.output
    return files, zones, db, json.loads(result.output)


def test_process_reports_where_its_time_went(processed):
    stages = processed[3]["stage_seconds"]
    (video,) = processed[3]["videos"]
    assert video["seconds"] == stages  # one video: its split is the run's
    for stage in ("decode", "detect", "tracker", "analytics", "tables", "database", "wall"):
        assert stages[stage] > 0, stage
    assert "detector" not in stages  # precomputed detections: no network ran
    # the detection thread (decode, detect) overlaps the tracker's (waiting, track, analytics, tables); each fits
    detection = stages["decode"] + stages["detect"]
    tracking = sum(stages[s] for s in ("waiting", "track", "analytics", "tables"))
    assert detection <= stages["wall"] and tracking <= stages["wall"]
    assert stages["track"] == pytest.approx(stages["tracker"] + stages["reid"], abs=1e-3)


def test_the_time_line_gives_shares_of_the_wall_time_or_seconds_when_stages_overlap():
    apart = {"wall": 10.0, "database": 0.0, "decode": 1.0, "detector": 6.0, "tracker": 2.0}
    assert _stage_split(apart) == "10.0 s in videos: decode 10% · detector 60% · tracker 20%"
    # the detector in two lanes beside the tracker: 14 s of stage time in 10 s of wall time, no share past 100 %
    side_by_side = {"wall": 10.0, "database": 0.0, "decode": 1.0, "detector": 11.0, "tracker": 2.0}
    line = _stage_split(side_by_side)
    assert line == (
        "10.0 s in videos: decode 1.0 s · detector 11.0 s · tracker 2.0 s (stages ran side by side: 14.0 s of work "
        "in all)"
    )


def _run(*args: str):
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result


def test_analyze_after_a_zone_change_recomputes_only_the_events(processed, tmp_path):
    files, zones, db, _ = processed
    same = _run("analyze", "--db", db, "--zones", zones, "--json", "--quiet")
    assert same.exit_code == 0, same.output
    before = _run("report", "flows", "--db", db, "--out", tmp_path / "a.csv")
    assert before.exit_code == 0
    changed = tmp_path / "zones"
    changed.mkdir()
    camera = yaml.safe_load((zones / "cam2.yaml").read_text())
    camera["lines"] = [line for line in camera["lines"] if line["id"] == "count_line"]
    (changed / "cam2.yaml").write_text(yaml.safe_dump(camera))
    assert _run("analyze", "--db", db, "--zones", changed, "--quiet").exit_code == 0
    assert _run("report", "flows", "--db", db, "--out", tmp_path / "b.csv").exit_code == 0
    lines_after = {row["line_id"] for row in csv.DictReader((tmp_path / "b.csv").open())}
    assert lines_after == {"count_line"}
    lines_before = {row["line_id"] for row in csv.DictReader((tmp_path / "a.csv").open())}
    assert {"count_line", "north_exit", "south_exit"} <= lines_before
    assert _run("analyze", "--db", db, "--zones", zones, "--quiet").exit_code == 0


def test_analyze_names_reviews_left_on_a_line_the_camera_file_no_longer_has(processed, tmp_path):
    """A line renamed: its crossings get the new id, so a 'counted twice' on the old one no longer applies."""
    import duckdb

    from app.store import Database
    from app.store.reviews import set_review

    files, zones, db, _ = processed
    copy = tmp_path / "t.duckdb"
    shutil.copy(db, copy)
    with duckdb.connect(str(copy), read_only=True) as connection:
        crossings = connection.sql(
            "SELECT c.video_id, c.track_id, c.line_id, c.frame, t.first_frame, t.last_frame FROM line_crossings c "
            "JOIN tracks t USING (video_id, track_id) WHERE c.line_id = 'count_line' ORDER BY c.frame LIMIT 2"
        ).fetchall()
    for (video_id, track_id, line_id, frame, first, last), decision in zip(crossings, ("duplicate", "confirm")):
        Database(copy).run(set_review, (video_id, track_id, line_id, frame), (first, last), decision, None, "ana",
                           datetime(2026, 12, 24))  # fmt: skip
    renamed = tmp_path / "zones"
    renamed.mkdir()
    camera = yaml.safe_load((zones / "cam2.yaml").read_text())
    for line in camera["lines"]:
        line["id"] = "main_line" if line["id"] == "count_line" else line["id"]
    (renamed / "cam2.yaml").write_text(yaml.safe_dump(camera))
    same = _run("analyze", "--db", copy, "--zones", zones, "--quiet")
    assert same.exit_code == 0 and "note:" not in same.stderr, same.output
    result = _run("analyze", "--db", copy, "--zones", renamed, "--quiet")
    assert result.exit_code == 0, result.output
    assert (
        "note: camera cam2: 2 review(s) of crossings of line 'count_line', which its camera file no longer has, 1 of "
        "them 'counted twice', which no longer apply; verdicts on the vehicles (confirmed, re-classed, not a "
        "vehicle) still hold at every line they cross"
    ) in result.stderr
    rerun = tmp_path / "rerun.duckdb"
    shutil.copy(copy, rerun)
    video = files.video
    dets = video.parent.parent / "dets"
    args = ["process", str(video), "--db", rerun, "--detections", str(dets), "--quiet"]
    assert "note:" not in _run(*args, "--zones", zones).stderr  # re-analysed back: count_line is there again
    processed_again = _run(*args, "--zones", renamed)  # re-analysed, as analyze does
    assert processed_again.exit_code == 0 and "review(s) of crossings of line 'count_line'" in processed_again.stderr


def test_flow_report_totals_equal_the_truth_on_perfect_detections(processed, tmp_path):
    files, _, db, _ = processed
    out = tmp_path / "flows.csv"
    assert _run("report", "flows", "--db", db, "--camera", "cam2", "--out", out).exit_code == 0
    truth = json.loads(files.truth.read_text())["line_counts"]["count_line"]
    rows = [r for r in csv.DictReader(out.open()) if r["line_id"] == "count_line"]
    for direction, per_class in truth.items():
        got = sum(int(r["total"]) for r in rows if r["direction"] == direction)
        assert abs(got - sum(per_class.values())) <= 1, (direction, got, per_class)
    first = min(r["interval_start"] for r in rows)
    inside = (datetime.fromisoformat(first) + timedelta(minutes=5)).isoformat()
    widened = _run("report", "flows", "--db", db, "--from", inside, "--out", out)
    assert widened.exit_code == 0 and "note: the flows report counts whole intervals: " in widened.output
    assert "asked, widened to whole 15-min intervals" in widened.output
    assert "note:" not in _run("report", "flows", "--db", db, "--from", first.replace(" ", "T"), "--out", out).output
    speeds = _run("report", "speeds", "--db", db, "--out", tmp_path / "speeds.csv")  # cam2 is calibrated
    assert speeds.exit_code == 0 and "note:" not in speeds.output
    before = _run("report", "speeds", "--db", db, "--to", first.replace(" ", "T"), "--out", tmp_path / "s.csv")
    assert before.exit_code == 0 and "note: no crossing of this period has a speed" in before.output


def test_report_formats_and_bad_options(processed, tmp_path):
    _, _, db, _ = processed
    html = tmp_path / "r.html"
    assert _run("report", "summary", "--db", db, "--format", "html", "--out", html).exit_code == 0
    assert "data:image/png;base64," in html.read_text()
    bad = _run("report", "flows", "--db", db, "--interval", "7min", "--out", tmp_path / "x.csv")
    assert bad.exit_code == 2 and "--interval" in bad.output
    missing = _run("report", "flows", "--db", tmp_path / "none.duckdb", "--out", tmp_path / "x.csv")
    assert missing.exit_code == 2 and not (tmp_path / "none.duckdb").exists()


def test_zones_validate_and_preview(processed, tmp_path):
    files, zones, _, _ = processed
    ok = _run("zones", "validate", zones / "cam2.yaml")
    assert ok.exit_code == 0 and "ok" in ok.output
    folder = _run("zones", "validate", zones)  # a zones folder: each of its camera files
    assert folder.exit_code == 0 and f"{zones / 'cam2.yaml'}: ok" in folder.output, folder.output
    on_edge = tmp_path / "edge.yaml"
    camera = yaml.safe_load((zones / "cam2.yaml").read_text())
    width, height = camera["frame_size"]
    camera["lines"][0]["points"] = [[0, 20], [0, height - 20]]  # on the left edge: leaving boxes never cross it
    on_edge.write_text(yaml.safe_dump(camera))
    edge = _run("zones", "validate", on_edge)
    assert edge.exit_code == 0 and f"warning: {on_edge}: lines[0] (" in edge.output, edge.output
    assert "lies on the frame's left edge, where a box is clipped" in edge.output
    assert "lies on the frame's" not in ok.output
    (tmp_path / "empty").mkdir()
    empty = _run("zones", "validate", tmp_path / "empty")
    assert empty.exit_code == 2 and "no camera file (*.yaml) in this folder" in empty.output, empty.output
    broken = tmp_path / "bad.yaml"
    camera = yaml.safe_load((zones / "cam2.yaml").read_text())
    camera["lines"][0]["points"] = [[10, 10], [10, 10]]
    broken.write_text(yaml.safe_dump(camera))
    bad = _run("zones", "validate", broken)
    assert bad.exit_code == 2 and "lines[0].points" in bad.output
    nothing = tmp_path / "nothing.yaml"
    nothing.write_text("camera: nothing\nframe_size: [640, 360]\n")
    warned = _run("zones", "validate", nothing)
    assert warned.exit_code == 0 and "warning: " in warned.output and "nothing is counted" in warned.output
    assert f"{nothing}: ok (0 lines, 0 polygons, frame 640x360)" in warned.output
    single = tmp_path / "single.yaml"
    single.write_text(
        "camera: single\nframe_size: [640, 360]\n"
        "lines:\n  - {id: l1, points: [[0, 10], [600, 10]], directions: [a, b]}\n"
    )
    assert f"{single}: ok (1 line, 0 polygons, frame 640x360)" in _run("zones", "validate", single).output
    png = tmp_path / "p.png"
    assert _run("zones", "preview", zones / "cam2.yaml", files.video, "--out", png).exit_code == 0
    movie = _run("zones", "preview", zones / "cam2.yaml", "--out", tmp_path / "p.mp4")
    assert movie.exit_code == 2 and "must end in .png or .jpg" in movie.output, movie.output
    assert cv2.imread(str(png)).shape == (360, 640, 3)


def test_import_tracks_then_render(processed, tmp_path):
    files, zones, db, _ = processed
    imported = tmp_path / "i.duckdb"
    result = _run(
        "db",
        "import-tracks",
        files.gt,
        "--camera",
        "cam2",
        "--fps",
        "10",
        "--start",
        "2026-05-04T07:00:00",
        "--db",
        imported,
        "--zones",
        zones,
    )
    assert result.exit_code == 0, result.output
    assert "crossings" in result.output and " 0 crossings" not in result.output and "note:" not in result.output
    args = ["db", "import-tracks", files.gt, "--fps", "10", "--start", "2026-05-04T07:00:00", "--db", imported]
    moved = _run(*args, "--camera", "cam7", "--zones", zones)  # the same file under another camera
    assert moved.exit_code == 0 and "was imported before, as camera cam2 from 2026-05-04 07:00:00" in moved.output
    assert (
        f"camera cam7 has no camera file (no cam7.yaml in {zones})" in moved.output and " 0 crossings" in moved.output
    )
    out = tmp_path / "a.mp4"
    rendered = _run("render", files.video, "--db", db, "--out", out)
    assert rendered.exit_code == 0, rendered.output
    capture = cv2.VideoCapture(str(out))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 150
    capture.release()
    other = tmp_path / "other.yaml"  # another camera's file would draw its lines beside this camera's counts
    other.write_text((zones / "cam2.yaml").read_text().replace("camera: cam2", "camera: cam9"))
    refused = _run("render", files.video, "--db", db, "--zones", other, "--out", tmp_path / "b.mp4")
    assert refused.exit_code == 2 and "'cam9' is another camera's camera file" in refused.output, refused.output
    assert not (tmp_path / "b.mp4").exists()
    assert _run("render", files.video, "--db", db, "--zones", zones / "cam2.yaml", "--out", out).exit_code == 0
    nested = tmp_path / "new" / "a.mp4"  # a missing folder, as every command with --out treats it
    missing = _run("render", files.video, "--db", db, "--out", nested)
    assert missing.exit_code == 2 and "give --create-dirs" in missing.output and not nested.parent.exists()


@pytest.mark.parametrize("module", ["app", "app.cli"])
def test_python_dash_m_runs_the_command_line(module):
    done = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("traffic-job, version"), done.stderr
