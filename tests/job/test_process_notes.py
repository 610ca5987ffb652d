"""What process tells of the videos it is given: two videos of one camera that share recording time (the run that
stores the second says so, the flows and summary reports warn under that camera), a named file that is no video
(skipped, not stored), a database error while checking (a note, not a failed run), and a failure of the driver
itself (named on the video, not taken for a signal)."""

from __future__ import annotations

import shutil
from datetime import datetime, timedelta
from pathlib import Path

import duckdb
from click.testing import CliRunner

from app.cli import main
from app.errors import DatabaseError
from app.report.flows import overlapping_videos
from app.store import report_queries
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

START = datetime(2026, 5, 4, 7)


def _clip(root, seed: int = 3, offset_s: float = 0.0, seconds: float = 5.0, dets=None):
    """A synthetic clip of camera cam2 starting ``offset_s`` after START, in ``root/videos``, its det file in
    ``dets`` (default ``root/dets``) and its camera file in ``root/zones``; returns the clip's files."""
    (root / "zones").mkdir(exist_ok=True)
    files = render_scene(
        SceneSpec(duration_s=seconds, seed=seed),
        root / "videos",
        camera="cam2",
        start=START + timedelta(seconds=offset_s),
    )
    dets = root / "dets" if dets is None else dets
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.0, jitter_px=0.0)
    shutil.copy(files.zones, root / "zones" / "cam2.yaml")
    return files


def _video(path: str, start_s: float, seconds: float, camera: str = "cam2", video_id: int = 0) -> dict:
    return {
        "camera_id": camera,
        "video_id": video_id,
        "path": path,
        "recorded_at": START + timedelta(seconds=start_s),
        "fps": 10.0,
        "frame_count": int(seconds * 10),
        "last_track_ts": None,
    }


def test_only_videos_of_one_camera_that_share_a_second_or_more_are_paired():
    a, b = _video("a.mp4", 0, 60, video_id=1), _video("b.mp4", 50, 60, video_id=2)
    later = _video("c.mp4", 110.5, 60, video_id=3)  # starts 0.5 s before b ends: a start time's rounding
    inside = _video("d.mp4", 10, 5, video_id=4)  # wholly inside a
    other_camera = _video("e.mp4", 0, 60, camera="cam9", video_id=5)
    pairs = overlapping_videos([later, b, a, inside, other_camera])
    assert [(x["path"], y["path"], hi - lo) for x, y, (lo, hi) in pairs] == [
        ("a.mp4", "d.mp4", timedelta(seconds=5)),
        ("a.mp4", "b.mp4", timedelta(seconds=10)),
    ]


def test_the_run_and_the_reports_name_two_videos_that_overlap_in_time(tmp_path):
    videos, dets, zones = tmp_path / "videos", tmp_path / "dets", tmp_path / "zones"
    # 15 s each: the first two share 5 s, the third none
    names = [_clip(tmp_path, seed, offset_s, 15).video.name for seed, offset_s in ((3, 0), (4, 10), (5, 30))]
    db = tmp_path / "t.duckdb"
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if "shares" in line]
    assert notes == [
        f"note: {videos / names[1]} shares 0.1 min of recording with {videos / names[0]} (camera cam2, from "
        "2026-05-04 07:00:10 UTC): both are counted, so the flows count that time's vehicles twice; check the "
        "start times, or keep one of the two"
    ]
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0 and "shares" not in again.stderr  # said by the run that stored them, not every run
    for kind in ("flows", "summary"):
        out = tmp_path / f"{kind}.html"
        report = CliRunner().invoke(main, ["report", kind, "--db", str(db), "--out", str(out)])
        assert report.exit_code == 0, report.output
        page = out.read_text()
        pair = f"{names[0]} and {names[1]} (0.1 min from 2026-05-04 07:00)"
        assert f"Videos that overlap in time:</strong> {pair}" in page
        assert names[2] not in page.split("Videos that overlap in time")[1].split("</p>")[0]
    for start, warned in (("07:00:30", True), ("07:15", False)):  # 07:00:30 is widened to 07:00, which holds it
        out = tmp_path / "period.html"
        args = ["report", "flows", "--db", str(db), "--interval", "15", "--from", f"2026-05-04T{start}"]
        report = CliRunner().invoke(main, [*args, "--to", "2026-05-04T07:30", "--out", str(out)])
        assert report.exit_code == 0, report.output
        assert ("overlap in time" in out.read_text()) is warned, start


def test_a_database_error_while_checking_for_overlaps_is_a_note_not_a_failed_run(tmp_path, monkeypatch):
    videos, dets, zones = tmp_path / "videos", tmp_path / "dets", tmp_path / "zones"
    _clip(tmp_path)

    def unavailable(connection, camera=None):
        raise DatabaseError("the database file went away")

    monkeypatch.setattr(report_queries, "camera_videos", unavailable)
    args = ["process", str(videos), "--db", str(tmp_path / "t.duckdb"), "--zones", str(zones), "--quiet"]
    result = CliRunner().invoke(main, [*args, "--detections", str(dets)])
    assert result.exit_code == 0, result.output
    assert "note: could not check camera cam2's videos for overlapping recordings: the database file went away" in (
        result.stderr
    )
    assert "1 done" in result.output


def test_a_named_file_that_matches_no_video_pattern_is_skipped_not_stored(tmp_path):
    """`process videos/*` names the det files beside the videos: a decoder that reads a text file as frames once
    stored one as a video, its made-up vehicles counted with the camera's."""
    videos, zones = tmp_path / "videos", tmp_path / "zones"
    files = _clip(tmp_path, dets=videos)
    det = videos / f"{files.video.stem}.txt"
    upper = files.video.with_name(files.video.stem + "_b.AVI")
    shutil.copy(files.video, upper)
    shutil.copy(det, videos / f"{upper.stem}.det.txt")
    named = [str(files.video), str(det), str(upper)]
    args = ["process", *named, "--db", str(tmp_path / "t.duckdb"), "--zones", str(zones), "--quiet"]
    result = CliRunner().invoke(main, [*args, "--detections", str(videos)])
    assert result.exit_code == 0, result.output
    assert f"{det} (its name matches none of input.patterns (*.mp4, *.avi, *.mkv, *.mov)" in result.stderr
    assert "1 done" in result.output and upper.name in result.output  # the .AVI copy is a video (of stored content)


def test_a_failure_of_the_driver_itself_is_named_on_the_video_not_taken_for_a_signal(tmp_path, monkeypatch):
    from app.job import driver

    videos, dets, zones = tmp_path / "videos", tmp_path / "dets", tmp_path / "zones"
    _clip(tmp_path)

    def broken(self, claimed, result):
        raise RuntimeError("a bug")

    monkeypatch.setattr(driver._BatchRun, "_finish", broken)
    db = tmp_path / "t.duckdb"
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code != 0
    with duckdb.connect(str(db), read_only=True) as connection:
        [(status, error)] = connection.sql("SELECT status, error FROM videos").fetchall()
    assert (
        status == "failed" and error == "interrupted: RuntimeError (a bug) stopped run 1 before this video was stored"
    )


def test_a_run_that_reanalyses_some_videos_of_a_camera_names_the_others_left_on_the_old_camera_file(tmp_path):
    videos, dets, zones = tmp_path / "videos", tmp_path / "dets", tmp_path / "zones"
    names = [_clip(tmp_path, seed, offset_s).video for seed, offset_s in ((3, 0), (4, 60))]
    db = tmp_path / "t.duckdb"
    common = ["--db", str(db), "--zones", str(zones), "--detections", str(dets), "--quiet"]
    assert CliRunner().invoke(main, ["process", str(videos), *common]).exit_code == 0
    camera = (zones / "cam2.yaml").read_text()
    (zones / "cam2.yaml").write_text(camera.replace("id: count_line", "id: main_line"))
    result = CliRunner().invoke(main, ["process", str(names[0]), *common])
    assert result.exit_code == 0 and "1 re-analysed" in result.output, result.output
    assert (
        f"note: camera cam2: 1 other stored video(s) ({names[1]}) have their events from an earlier camera file or "
        "analytics settings; `traffic-job analyze --camera cam2` recomputes them"
    ) in result.stderr
    everything = CliRunner().invoke(main, ["process", str(videos), *common])
    assert everything.exit_code == 0 and "other stored video" not in everything.stderr


def test_a_start_time_read_from_the_files_modification_time_is_pointed_out(tmp_path):
    videos, dets = tmp_path / "videos", tmp_path / "dets"
    files = render_scene(SceneSpec(duration_s=5, seed=3), tmp_path / "scene", camera="cam2", start=START)
    videos.mkdir()
    shutil.copy(files.video, videos / "clip.avi")  # no camera and time in the name, no sidecar
    noisy_detections(files.gt, dets / "clip.txt", drop=0.0, jitter_px=0.0)
    args = ["process", str(videos), "--db", str(tmp_path / "t.duckdb"), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert (
        f"note: 1 video(s) stored with the start time of their file's modification time ({videos / 'clip.avi'})"
    ) in result.stderr
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0 and "modification time" not in again.stderr  # said when stored, not every night


def test_pattern_names_another_kind_of_video_file(tmp_path):
    files = _clip(tmp_path)
    stream = files.video.with_suffix(".ts")
    files.video.rename(stream)
    (tmp_path / "dets" / f"{files.video.stem}.txt").rename(tmp_path / "dets" / f"{stream.stem}.txt")
    args = ["process", str(stream), "--db", str(tmp_path / "t.duckdb"), "--detections", str(tmp_path / "dets")]
    refused = CliRunner().invoke(main, [*args, "--quiet"])
    assert refused.exit_code == 2 and "if it is a video, add its pattern there or give --pattern" in refused.stderr
    result = CliRunner().invoke(main, [*args, "--quiet", "--pattern", "*.ts"])
    assert result.exit_code == 0 and "1 done" in result.output, result.output


def test_a_camera_under_the_letterbox_is_pointed_to_own_size_once(tmp_path):
    """The demo weights' letterbox is 256: a camera of 160x96 and 192x108 videos is enlarged to it (one note for the
    camera), a 320x180 one is not."""
    weights = Path(__file__).resolve().parents[2] / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"
    (tmp_path / "zones").mkdir()
    for camera, sizes in (("small", ((160, 96), (192, 108))), ("big", ((320, 180), (320, 180)))):
        for seed, (width, height) in enumerate(sizes, 1):  # the small camera's two sizes: one note
            start = START + timedelta(seconds=10 * seed)
            spec = SceneSpec(width=width, height=height, duration_s=2.0, seed=seed)
            files = render_scene(spec, tmp_path / "videos", camera=camera, start=start)
        shutil.copy(files.zones, tmp_path / "zones" / f"{camera}.yaml")
    args = ["process", str(tmp_path / "videos"), "--zones", str(tmp_path / "zones"), "--weights", str(weights)]
    result = CliRunner().invoke(main, [*args, "--db", str(tmp_path / "a.duckdb"), "--quiet"])
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if "own_size" in line]
    assert notes == [
        "note: camera small's 160x96 videos are enlarged to the detector's 256 px letterbox: [detector] own_size = "
        "true (--own-size) also detects each frame at its own size, which on a 320x240 camera counted vehicles the "
        "enlarged frame scored too low (docs/count-errors.md; it is job-wide, and re-detects every stored video once)"
    ]
    with_it = CliRunner().invoke(main, [*args, "--db", str(tmp_path / "b.duckdb"), "--quiet", "--own-size"])
    assert with_it.exit_code == 0 and "own_size = true" not in with_it.stderr, with_it.output
