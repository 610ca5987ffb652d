"""Hostile inputs beside the videos (sidecars, headers, names): each fails only its own video with a one-line
reason, the rest of the run goes on, and the reports still work on the database afterwards."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest
import yaml
from rel_support import Archive, assert_no_half_written_video, query, run_cli

SIDECARS = {
    "nested.avi": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "late-offset.avi": ('{"recorded_at": "9999-12-31T23:59:59-05:00"}', "is not between 1970 and 2100"),
    "early-offset.avi": ('{"recorded_at": "0001-01-01T00:00:00+05:00"}', "is not between 1970 and 2100"),
    "year-9999.avi": ('{"recorded_at": "9999-12-31T23:59:59"}', "is not between 1970 and 2100"),
}
"""Video name -> (its sidecar ``<name>.json``, words of its error). Each once aborted the run or the reports."""


def _with_fps(data: bytes, scale: int, rate: int) -> bytes:
    """An AVI whose stream header says ``rate / scale`` frames per second (``strh`` dwScale, dwRate)."""
    out = bytearray(data)
    at = out.index(b"strh") + 28  # 'strh', size, fccType, fccHandler, dwFlags, wPriority+wLanguage, dwInitialFrames
    out[at : at + 8] = struct.pack("<II", scale, rate)
    return bytes(out)


@pytest.fixture(scope="module")
def hostile(archive: Archive, tmp_path_factory) -> tuple[Archive, Path]:
    """One good clip of ``archive`` and a video for each hostile input, each with its own content and det file."""
    root = tmp_path_factory.mktemp("hostile")
    hostile = Archive(root)
    for folder in (hostile.videos, hostile.detections, hostile.zones):
        folder.mkdir()
    good = archive.clips()[0]
    shutil.copy(good, hostile.videos)
    shutil.copy(archive.zones / "cam1.yaml", hostile.zones)
    det = archive.detections / f"{good.stem}.txt"
    shutil.copy(det, hostile.detections)
    data = good.read_bytes()
    for i, (name, (sidecar, _)) in enumerate(SIDECARS.items()):
        (hostile.videos / name).write_bytes(data + bytes(i + 1))  # trailing bytes: its own content hash
        (hostile.videos / f"{name}.json").write_text(sidecar)
        shutil.copy(det, hostile.detections / f"{Path(name).stem}.txt")
    (hostile.videos / "slow.avi").write_bytes(_with_fps(data, 1_000_000_000, 1))  # 1e-9 fps
    shutil.copy(det, hostile.detections / "slow.txt")
    return hostile, good


def test_each_hostile_input_fails_alone_and_the_reports_still_work(hostile, tmp_path):
    archive, good = hostile
    db = tmp_path / "traffic.duckdb"
    result = run_cli(archive.process_args(db))
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    errors = dict(query(db, "SELECT regexp_extract(path, '[^/]+$'), error FROM videos WHERE status = 'failed'"))
    expected = {name: words for name, (_, words) in SIDECARS.items()}
    expected["slow.avi"] = "frame rate is 1e-09 fps, not between 0.01 and 1000"
    assert set(errors) == set(expected), errors
    for name, words in expected.items():
        assert words in errors[name] and "\n" not in errors[name], (name, errors[name])
    assert query(db, "SELECT regexp_extract(path, '[^/]+$') FROM videos WHERE status = 'done'") == [(good.name,)]
    assert_no_half_written_video(db)
    for kind in ("flows", "summary"):
        report = run_cli(["report", kind, "--db", str(db), "--out", str(tmp_path / f"{kind}.csv")])
        assert report.returncode == 0, report.stderr


def test_links_keep_their_names_and_what_is_no_video_is_listed_once(archive: Archive, tmp_path):
    """A link's own name gives camera and start; the file it points to is processed once; dangling links, link
    loops and folders named like videos are listed as skipped; videos that name no camera are pointed out."""
    folder = Archive(tmp_path / "input")
    for sub in (folder.videos, folder.detections, folder.zones):
        sub.mkdir(parents=True)
    shutil.copy(archive.zones / "cam1.yaml", folder.zones)
    clip, det = archive.clips()[0], archive.detections / f"{archive.clips()[0].stem}.txt"
    shutil.copy(clip, folder.videos / "clip.avi")
    link = folder.videos / "cam1_20240101T090000.avi"
    link.symlink_to("clip.avi")
    (folder.videos / "nameless.avi").write_bytes(clip.read_bytes() + b"\0")
    (folder.videos / "gone.avi").symlink_to("missing.avi")
    (folder.videos / "loop.avi").symlink_to("loop.avi")
    (folder.videos / "folder.avi").mkdir()
    for stem in ("clip", link.stem, "nameless"):
        shutil.copy(det, folder.detections / f"{stem}.txt")
    db = tmp_path / "traffic.duckdb"

    result = run_cli(folder.process_args(db))
    assert result.returncode == 0, result.stderr
    skipped = [line for line in result.stderr.splitlines() if line.startswith("skipped ")]
    assert len(skipped) == 1 and skipped[0].startswith("skipped 3 path(s)"), result.stderr
    for name, reason in (
        ("gone.avi", "dangling symbolic link to missing.avi"),
        ("loop.avi", "symbolic link loop"),
        ("folder.avi", "a folder, not a video file"),
    ):
        assert f"{folder.videos / name} ({reason})" in skipped[0]
    assert f"{folder.videos / 'clip.avi'}: the same file as {link}" in result.stderr
    notes = [line for line in result.stderr.splitlines() if line.startswith("note: ")]
    assert len(notes) == 2 and "1 video(s) name no camera (nameless.avi)" in notes[0], result.stderr
    assert "1 video(s) stored with the start time of their file's modification time" in notes[1]  # and nameless
    rows = query(
        db, "SELECT regexp_extract(path, '[^/]+$'), camera_id, recorded_at, start_source FROM videos ORDER BY 1"
    )
    assert rows[0][:2] == (link.name, "cam1") and rows[0][3] == "filename"
    assert rows[0][2].isoformat() == "2024-01-01T09:00:00"
    assert [r[:2] for r in rows[1:]] == [("nameless.avi", "default")]

    again = run_cli(folder.process_args(db))
    assert again.returncode == 0, again.stderr
    row = next(line for line in again.stdout.splitlines() if line.startswith(link.name))
    assert row.split()[1:4] == ["skipped", "-", "-"], row  # not "0 tracks, 0 frames"


def _two_clips_one_det_file_to_write(archive: Archive, tmp_path):
    """An input folder with the archive's first two clips and camera file, and the first clip's det file; returns it
    and the second clip, whose det file the test writes."""
    folder = Archive(tmp_path / "input")
    for sub in (folder.videos, folder.detections, folder.zones):
        sub.mkdir(parents=True)
    shutil.copy(archive.zones / "cam1.yaml", folder.zones)
    good, other = archive.clips()[:2]
    for clip in (good, other):
        shutil.copy(clip, folder.videos / clip.name)
    shutil.copy(archive.detections / f"{good.stem}.txt", folder.detections / f"{good.stem}.txt")
    return folder, other


def test_a_camera_file_drawn_on_a_frame_of_another_shape_is_pointed_out(archive: Archive, tmp_path):
    """A camera file drawn on a frame of another shape (the 4:3 stream's file for a 16:9 video) has its zones
    stretched to fit without a word; the run now says so, once per camera, and one of the same shape says nothing."""
    folder, other = _two_clips_one_det_file_to_write(archive, tmp_path)
    shutil.copy(archive.detections / f"{other.stem}.txt", folder.detections / f"{other.stem}.txt")
    camera = yaml.safe_load((archive.zones / "cam1.yaml").read_text())
    width, height = camera["frame_size"]
    camera["frame_size"] = [width * 2, height * 2]  # the same shape, another size: nothing to say
    (folder.zones / "cam1.yaml").write_text(yaml.safe_dump(camera))
    db = tmp_path / "traffic.duckdb"
    same_shape = run_cli(folder.process_args(db))
    assert same_shape.returncode == 0 and "stretched" not in same_shape.stderr, same_shape.stderr
    camera["frame_size"] = [width, height * 4 // 3]
    (folder.zones / "cam1.yaml").write_text(yaml.safe_dump(camera))
    result = run_cli(folder.process_args(db))
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if "stretched" in line]
    assert len(notes) == 1 and f"drawn on a {width}x{height * 4 // 3} frame, another shape" in notes[0], notes


def test_a_camera_file_saved_under_another_name_is_pointed_out(archive: Archive, tmp_path):
    """A camera file not named for its camera is found for no video: the run says which camera has no file, and
    `zones validate` of the folder says which file is misnamed; named right, the same video is counted."""
    folder = Archive(tmp_path / "input")
    for sub in (folder.videos, folder.detections, folder.zones):
        sub.mkdir(parents=True)
    clip = archive.clips()[0]
    video = folder.videos / "cam1_20240101T090000.avi"
    shutil.copy(clip, video)
    shutil.copy(archive.detections / f"{clip.stem}.txt", folder.detections / f"{video.stem}.txt")
    shutil.copy(archive.zones / "cam1.yaml", folder.zones / "site.yaml")
    db = tmp_path / "traffic.duckdb"

    result = run_cli(folder.process_args(db))
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if line.startswith("note: ")]
    assert notes == [
        f"note: 1 camera(s) of these videos have no camera file ({folder.zones / 'cam1.yaml'}), so this run "
        f"counts nothing in their videos (counts stored before are kept): the job finds a camera's file by "
        f"its name (`traffic-job zones validate {folder.zones}` warns of a file named for another camera)"
    ], result.stderr
    assert query(db, "SELECT count(*) FROM line_crossings") == [(0,)]
    checked = run_cli(["zones", "validate", str(folder.zones)])
    assert checked.returncode == 0, checked.stderr
    assert f"warning: {folder.zones / 'site.yaml'}: its camera is 'cam1', but the job finds" in checked.stderr

    (folder.zones / "site.yaml").rename(folder.zones / "cam1.yaml")
    again = run_cli(folder.process_args(db))
    assert again.returncode == 0 and "note: " not in again.stderr, again.stderr
    assert query(db, "SELECT count(*) FROM line_crossings")[0][0] > 0
    checked = run_cli(["zones", "validate", str(folder.zones)])
    assert checked.returncode == 0 and "its camera is" not in checked.stderr, checked.stderr


def test_one_det_file_for_several_videos_is_refused_before_anything_is_written(archive: Archive, tmp_path):
    """``--detections`` takes a folder of det files named after their videos; one det file is one video's, and
    given for several it would track every video on that video's boxes."""
    one = archive.detections / f"{archive.clips()[0].stem}.txt"
    db = tmp_path / "traffic.duckdb"
    args = ["process", str(archive.videos), "--db", str(db), "--zones", str(archive.zones), "--detections", str(one)]
    result = run_cli(args)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"error: command line: detector.detections_dir: {one} is one det file, but there are {len(archive.clips())} "
        "videos to process; give the folder of det files, each named after its video (<video stem>.txt)"
    ]
    assert not db.exists()
    alone = run_cli(["process", str(archive.clips()[0]), *args[2:]])  # one video and its own det file
    assert alone.returncode == 0, alone.stderr
    assert query(db, "SELECT count(*) FROM tracks")[0][0] > 0


def _process_expecting_failures(folder: Archive, tmp_path):
    """Process ``folder`` into a new database, expecting exit 1; returns the database and ``{file name: error}`` of
    its failed videos."""
    db = tmp_path / "traffic.duckdb"
    result = run_cli(folder.process_args(db))
    assert result.returncode == 1, result.stderr
    return db, dict(query(db, "SELECT regexp_extract(path, '[^/]+$'), error FROM videos WHERE status = 'failed'"))


def test_a_det_file_of_another_frame_size_fails_that_video_alone(archive: Archive, tmp_path):
    """A det file made at twice the video's size (another encode of the clip) was tracked on boxes at the wrong
    scale, half of them outside the frame, and stored as done: the video fails, naming the box, and rolls back."""
    folder, scaled = _two_clips_one_det_file_to_write(archive, tmp_path)
    rows = [line.split(",") for line in (archive.detections / f"{scaled.stem}.txt").read_text().splitlines()]
    doubled = [",".join([r[0], r[1], *(f"{2 * float(v):g}" for v in r[2:6]), *r[6:]]) for r in rows]
    (folder.detections / f"{scaled.stem}.txt").write_text("\n".join(doubled) + "\n")
    db, errors = _process_expecting_failures(folder, tmp_path)
    assert list(errors) == [scaled.name]
    assert "lies outside the video's" in errors[scaled.name] and "made at another frame size" in errors[scaled.name]
    assert query(db, "SELECT count(DISTINCT video_id) FROM tracks") == [(1,)]


def test_a_det_file_reaching_past_its_video_fails_that_video_alone(archive: Archive, tmp_path):
    """Another video's det file (here the right one shifted 10 s on) gave "done, 0 tracks" without a word: the
    video fails, naming the frames, and the others are done."""
    folder, shifted = _two_clips_one_det_file_to_write(archive, tmp_path)
    lines = (archive.detections / f"{shifted.stem}.txt").read_text().splitlines()
    moved = [f"{int(line.split(',', 1)[0]) + 100},{line.split(',', 1)[1]}" for line in lines]
    (folder.detections / f"{shifted.stem}.txt").write_text("\n".join(moved) + "\n")
    db, errors = _process_expecting_failures(folder, tmp_path)
    assert list(errors) == [shifted.name]
    assert "has detections up to frame" in errors[shifted.name] and "another video's det file" in errors[shifted.name]
    assert query(db, "SELECT count(*) FROM videos WHERE status = 'done'") == [(1,)]
