"""``--job`` on every command that reads settings: the job file's setting changes the result, an option given
still wins over it, and without ``--job`` the command's own defaults hold."""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

import click
import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from app.cli import main
from app.cli_common import SAMPLE_RATE, job_config, setting
from app.train.synthetic import synthetic_dataset
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

WEIGHTS = Path(__file__).resolve().parents[1] / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"


def _run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_job")
    files = render_scene(SceneSpec(duration_s=4, seed=3), root / "videos", camera="cam2", start=datetime(2026, 5, 4, 7))
    zones = root / "zones"
    zones.mkdir()
    (zones / "cam2.yaml").write_text(files.zones.read_text())
    return files, zones


def _job(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _det_rows(folder: Path) -> list[list[str]]:
    (det,) = folder.glob("*.det.txt")
    return [line.split(",") for line in det.read_text().splitlines()]


def test_import_tracks_takes_the_job_files_database_zones_and_analytics(scene, tmp_path):
    files, zones = scene
    args = ["db", "import-tracks", files.gt, "--camera", "cam2", "--fps", "10", "--start", "2026-05-04T07:00:00"]
    plain = _run(*args, "--db", tmp_path / "plain.duckdb", "--zones", zones)
    assert " 0 crossings" not in plain
    job = _job(
        tmp_path / "job.toml",
        f'[output]\ndatabase = "job.duckdb"\nzones = "{zones}"\n[analytics]\nmin_crossing_distance_px = 100000.0\n',
    )
    from_job = _run(*args, "--job", job)
    assert " 0 crossings" in from_job and f"-> {tmp_path / 'job.duckdb'} " in from_job
    assert (tmp_path / "job.duckdb").is_file()
    given = _run(*args, "--job", job, "--db", tmp_path / "given.duckdb")
    assert "-> " + str(tmp_path / "given.duckdb") in given and (tmp_path / "given.duckdb").is_file()


def test_detect_takes_the_job_files_detector_settings_and_sampling_rate(scene, tmp_path):
    files, _ = scene
    _run("detect", files.video, "--weights", WEIGHTS, "--out", tmp_path / "plain")
    plain = _det_rows(tmp_path / "plain")
    assert len({r[0] for r in plain}) > 20  # of the 40 frames of 4 s at 10 fps
    job = _job(tmp_path / "job.toml", "[video]\nsample_fps = 2.0\n[detector]\nconf_threshold = 0.93\n")
    _run("detect", files.video, "--weights", WEIGHTS, "--out", tmp_path / "job", "--job", job)
    sampled = _det_rows(tmp_path / "job")
    assert len({r[0] for r in sampled}) <= 9 and min(float(r[6]) for r in sampled) >= 0.93
    _run("detect", files.video, "--weights", WEIGHTS, "--out", tmp_path / "given", "--job", job, "--conf", "0.5")
    given = _det_rows(tmp_path / "given")
    assert {r[0] for r in given} <= {r[0] for r in plain} and len({r[0] for r in given}) <= 9  # the job's rate
    assert len(given) > len(sampled) and min(float(r[6]) for r in given) < 0.93  # the option's threshold
    native = _job(tmp_path / "native.toml", '[video]\nsample_fps = "native"\n')
    _run("detect", files.video, "--weights", WEIGHTS, "--out", tmp_path / "native", "--job", native)
    assert _det_rows(tmp_path / "native") == plain


def test_detect_on_a_folder_says_what_it_skipped_and_which_video_failed(scene, tmp_path):
    files, _ = scene
    images = tmp_path / "images"
    images.mkdir()
    frame = np.zeros((48, 64, 3), np.uint8)
    for name in ("1.png", "2.png"):
        cv2.imwrite(str(images / name), frame)
    result = CliRunner().invoke(main, ["detect", str(images), "--weights", str(WEIGHTS), "--out",
                                       str(tmp_path / "a"), "--sample-fps", "5"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "note: an image folder has no frame rate: --sample-fps 5 does not apply" in result.output
    videos = tmp_path / "videos"
    videos.mkdir()
    (videos / "good.avi").symlink_to(files.video)
    (videos / "broken.mp4").write_bytes(b"not a video")
    result = CliRunner().invoke(main, ["detect", str(videos), "--weights", str(WEIGHTS), "--out", str(tmp_path / "b")])
    assert result.exit_code == 1
    assert (
        f"failed {videos / 'broken.mp4'}: " in result.output
        and f"wrote {tmp_path / 'b' / 'good.det.txt'}" in result.output
    )
    assert (tmp_path / "b" / "good.det.txt").stat().st_size > 0


def test_detector_eval_takes_the_job_files_detector_settings(tmp_path):
    data = synthetic_dataset(tmp_path / "data", n_clips=2, seed=7, val_clips=1, duration_s=1.0, size=(320, 180))
    args = ["detector", "eval", "--weights", WEIGHTS, "--data", data, "--json"]
    plain = json.loads(_run(*args))["mean"]
    job = _job(tmp_path / "job.toml", "[detector]\nconf_threshold = 0.95\n")
    strict = json.loads(_run(*args, "--job", job))["mean"]
    assert strict["recall"] < plain["recall"]
    assert json.loads(_run(*args, "--job", job, "--conf", "0.001"))["mean"] == plain


def test_a_bad_job_setting_is_one_line_naming_the_job_file(scene, tmp_path):
    files, _ = scene
    job = _job(tmp_path / "job.toml", "[detector]\nimg_size = 650\n")
    args = ["detect", files.video, "--weights", WEIGHTS, "--out", tmp_path / "x", "--job", job]
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == 2 and result.output.strip().startswith(f"error: {job}: detector.img_size: 650")


def test_an_option_given_as_native_overrides_the_job_files_rate(tmp_path):
    """``--sample-fps native`` is None, set on the command line: it wins over the job file's rate, as an option
    not given does not; the same option of a command with a default puts that default below the job file."""
    seen = []

    @click.command()
    @setting("video.sample_fps", "--sample-fps", type=SAMPLE_RATE)
    @setting("detector.backend", "--backend", default="torch")
    @click.option("--job", "job_file", type=click.Path(path_type=Path))
    def command(job_file):
        config = job_config(job_file)
        seen.append((config.video.sample_fps, config.detector.backend))

    job = _job(tmp_path / "job.toml", '[video]\nsample_fps = 5\n[detector]\nbackend = "onnx"\n')
    for args in ([], ["--job", job], ["--job", job, "--sample-fps", "native", "--backend", "torch"]):
        result = CliRunner().invoke(command, [str(a) for a in args])
        assert result.exit_code == 0, result.output
    assert seen == [(None, "torch"), (5.0, "onnx"), (None, "torch")]
    bad = CliRunner().invoke(command, ["--sample-fps", "fast"])
    assert bad.exit_code == 2 and "'fast' is not a number or 'native'" in bad.output
