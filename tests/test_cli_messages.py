"""One-line messages that name what the user typed (issue 15, item 22)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner

from app.cli import main


def _run(*args) -> tuple[int, str]:
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result.exit_code, result.output


def test_a_missing_weights_file_names_the_option(tmp_path: Path) -> None:
    code, out = _run("process", tmp_path, "--weights", tmp_path / "nope.pt", "--db", tmp_path / "t.duckdb")
    assert code == 2 and out.strip() == f"error: --weights: file {tmp_path / 'nope.pt'} not found"
    assert "<defaults>" not in out


def test_zones_naming_a_file_says_so(tmp_path: Path) -> None:
    camera = tmp_path / "c010.yaml"
    camera.write_text("camera: c010\n")
    code, out = _run("process", tmp_path, "--zones", camera, "--detections", tmp_path)
    assert code == 2 and "output.zones:" in out and "is a file; give the folder of camera files" in out


def test_render_refuses_an_output_it_cannot_write(tmp_path: Path) -> None:
    video, db = tmp_path / "v.avi", tmp_path / "t.duckdb"
    video.write_bytes(b"x")
    db.write_bytes(b"x")
    code, out = _run("render", video, "--db", db, "--out", tmp_path / "x.gif")
    assert code == 2 and "--out:" in out and "must end in .mp4 or .avi" in out and len(out.splitlines()) == 1


def test_zones_preview_of_a_frame_the_video_lacks_is_an_error(tmp_path: Path) -> None:
    camera = Path(__file__).resolve().parents[1] / "zones" / "example_c010.yaml"
    not_video = tmp_path / "notes.mp4"
    not_video.write_text("not a video")
    code, out = _run("zones", "preview", camera, not_video, "--out", tmp_path / "p.png")
    assert code == 2 and "no frame 0 to draw on" in out
    assert not (tmp_path / "p.png").exists()


def test_zones_preview_of_a_frame_past_the_end_of_a_video_is_an_error(tmp_path: Path) -> None:
    camera = Path(__file__).resolve().parents[1] / "zones" / "example_c010.yaml"
    video = tmp_path / "short.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for i in range(5):
        writer.write(np.full((48, 64, 3), 40 * i, np.uint8))
    writer.release()
    code, out = _run("zones", "preview", camera, video, "--frame", 99999, "--out", tmp_path / "p.png")
    assert code == 2 and "no frame 99999 to draw on" in out and len(out.splitlines()) == 1
    assert not (tmp_path / "p.png").exists()
    code, out = _run("zones", "preview", camera, video, "--frame", 4, "--out", tmp_path / "p.png")
    assert code == 0 and (tmp_path / "p.png").exists()  # the last frame is there to draw on


def test_import_tracks_refuses_a_camera_id_that_is_a_path(tmp_path: Path) -> None:
    zones = tmp_path / "zones"
    zones.mkdir()
    (tmp_path / "evilcam.yaml").write_text("camera: evilcam\n")  # outside --zones: must never be read
    tracks = tmp_path / "tracks.txt"
    tracks.write_text("1,1,10,10,20,20,1,0,-1,-1\n")
    code, out = _run(
        "db",
        "import-tracks",
        tracks,
        "--camera",
        "../evilcam",
        "--fps",
        "10",
        "--db",
        tmp_path / "t.duckdb",
        "--zones",
        zones,
    )
    assert code == 2 and "--camera: '../evilcam' is not a valid camera id" in out and len(out.splitlines()) == 1
    assert not (tmp_path / "t.duckdb").exists()


DEMO_WEIGHTS = Path(__file__).resolve().parents[1] / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"


def test_outputs_and_names_a_command_cannot_use_are_one_line_before_any_work(tmp_path: Path) -> None:
    folder, image = tmp_path / "a_folder", tmp_path / "frame.jpg"
    folder.mkdir()
    cv2.imwrite(str(image), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "a_file").write_text("")
    cases = [
        (("detector", "import", DEMO_WEIGHTS, "--out", folder), f"--out: {folder} is a folder, expected a file path"),
        (("detector", "export-onnx", DEMO_WEIGHTS, "--out", folder), "is a folder, expected a file path"),
        (("detector", "export-onnx", DEMO_WEIGHTS, "--out", tmp_path / "m.onnx", "--img-size", "100"),
         "--img-size: 100 must be a positive multiple of 32"),
        (("detector", "train", "--data", image, "--img-size", "0"), "--img-size: 0 must be a positive multiple of 32"),
        (("detector", "eval", "--weights", DEMO_WEIGHTS, "--data", image), "not a text file: expected a DATA.yaml"),
        (("detector", "train", "--data", image, "--model", "yolov9"), "--model: unknown architecture 'yolov9'"),
        (("detector", "train", "--data", image, "--out", tmp_path / "a_file"), "is a file, expected the folder"),
        (("reid", "train", "--out", folder, "--mot", image, image), "is a folder, expected a file path"),
        (("detect", image, "--weights", DEMO_WEIGHTS, "--out", tmp_path / "a_file"), "is a file, expected the folder"),
    ]  # fmt: skip
    for args, message in cases:
        code, out = _run(*args)
        assert code == 2 and message in out and len(out.strip().splitlines()) == 1, (args, out)
    assert not (tmp_path / "m.onnx").exists() and sorted(p.name for p in folder.iterdir()) == []


def test_a_training_run_is_not_overwritten_without_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "best.pt").write_bytes(b"a finished run")
    (tmp_path / "data.yaml").write_text("path: .\ntrain: images\nval: images\nnames: [car]\n")
    code, out = _run("detector", "train", "--data", tmp_path / "data.yaml", "--out", run)
    assert code == 2 and f"--out: {run} holds a run already (best.pt): --resume continues it" in out
    assert (run / "best.pt").read_bytes() == b"a finished run"


def test_a_folder_given_as_the_database_is_named_as_a_folder(tmp_path: Path) -> None:
    for args in (("report", "flows", "--out", tmp_path / "f.csv"), ("labels", "export", "--out", tmp_path / "l.csv")):
        code, out = _run(*args, "--db", tmp_path)
        assert (
            code == 2
            and out.strip() == f"error: {tmp_path}: is a folder; give the database file (traffic.duckdb, say) in it"
        ), (args, out)


def test_a_report_option_the_report_does_not_use_is_named_not_silently_ignored(tmp_path: Path) -> None:
    for kind, option, only in (
        ("accuracy", ("--interval", "1h"), "only the flows and summary reports do"),
        ("movements", ("--per", "interval"), "only the flows report does"),
        ("summary", ("--only-recorded",), "only the flows report does"),
    ):
        result = CliRunner().invoke(
            main, ["report", kind, *option, "--db", str(tmp_path / "t.duckdb"), "--out", str(tmp_path / "r.csv")]
        )
        assert f"note: {option[0]}: report {kind} does not use it ({only})" in result.stderr, result.output
        assert "no such database" in result.stderr  # and the report goes on (here, to the missing database)


def test_a_staging_place_no_shard_can_be_written_to_is_one_line_before_the_database_is_made(tmp_path: Path) -> None:
    (tmp_path / "a_file").write_text("")
    (tmp_path / "videos").mkdir()
    for staging, message in (
        (tmp_path / "a_file", f"scale.staging: {tmp_path / 'a_file'} is a file, expected a folder"),
        ("bogus://x", "scale.staging: 'bogus://x' cannot be opened: Unrecognized filesystem type"),
    ):
        code, out = _run("process", tmp_path / "videos", "--db", tmp_path / "t.duckdb", "--detections", tmp_path,
                         "--staging", staging)  # fmt: skip
        assert code == 2 and message in out and len(out.strip().splitlines()) == 1, out
    assert not (tmp_path / "t.duckdb").exists()


def test_db_upgrade_at_a_path_in_a_missing_folder_is_refused_unless_told(tmp_path: Path) -> None:
    typo = tmp_path / "zz" / "yy" / "t.duckdb"
    code, out = _run("db", "upgrade", "--db", typo)
    assert (
        code == 2
        and out == f"error: --db: folder {typo.parent} does not exist (check the path, or give --create-dirs)\n"
    )
    assert not (tmp_path / "zz").exists()
    code, out = _run("db", "upgrade", "--db", typo, "--create-dirs")
    assert code == 0 and typo.is_file(), out


def test_van_from_with_det_files_is_named_not_silently_ignored(tmp_path: Path) -> None:
    (tmp_path / "videos").mkdir()
    result = CliRunner().invoke(main, ["process", str(tmp_path / "videos"), "--db", str(tmp_path / "t.duckdb"),
                                       "--detections", str(tmp_path), "--van-from", "truck"])  # fmt: skip
    assert "note: detector.van_from (truck) has no effect with det files" in result.stderr, result.output
