"""Start-up paid only by the work that needs it: a rerun that skips or re-analyses every video never imports torch
(nor loads or exports the detector), one that detects on ONNX Runtime takes the cached graph and needs no torch
either, bad weights are still refused before anything is written, and without a
terminal the progress is whole lines (no carriage return): one as a video starts, one as it ends."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from app.cli import main
from app.common.progress import LineProgress
from app.detect.runtime import cpu_has_bf16
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

ROOT = Path(__file__).resolve().parents[2]
DEMO_WEIGHTS = ROOT / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"

PROBE = """
import json, sys
from app.cli import main
try:
    main(sys.argv[1:], prog_name="traffic-job")
except SystemExit as exc:
    code = exc.code
loaded = {name: name in sys.modules for name in ("torch", "onnx", "alembic")}
print(json.dumps({"exit": code, **loaded}), file=sys.stderr)
"""
"""``traffic-job ARGS`` in a new process; its last stderr line says whether torch, onnx and alembic were imported."""


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> tuple[Path, Path, Path]:
    """One 3 s clip of a calibrated camera, its detections and its camera file."""
    root = tmp_path_factory.mktemp("startup")
    files = render_scene(SceneSpec(duration_s=3, seed=21, arrivals_per_min=120), root / "render", camera="cam1",
                         start=datetime(2026, 3, 2, 8))  # fmt: skip
    (root / "videos").mkdir()
    shutil.copy(files.video, root / "videos" / files.video.name)
    noisy_detections(files.gt, root / "dets" / f"{files.video.stem}.txt", drop=0.0, jitter_px=1.0, seed=3)
    (root / "zones").mkdir()
    shutil.copy(files.zones, root / "zones" / "cam1.yaml")
    return root / "videos", root / "dets", root / "zones"


def probe(*args: str) -> tuple[dict, str]:
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, cwd=ROOT)
    *log, last = done.stderr.strip().splitlines()
    return json.loads(last), "\n".join(log) + done.stdout


def test_a_rerun_that_skips_or_reanalyses_never_imports_torch(clip, tmp_path):
    videos, _, zones = clip
    db = tmp_path / "t.duckdb"
    args = ["process", str(videos), "--db", str(db), "--weights", str(DEMO_WEIGHTS), "--quiet", "--json"]
    first = CliRunner().invoke(main, [*args, "--zones", str(zones)])
    assert first.exit_code == 0 and '"status": "done"' in first.output, first.output
    skipped, output = probe(*args, "--zones", str(zones))
    assert skipped == {"exit": 0, "torch": False, "onnx": False, "alembic": False}, output
    assert '"status": "skipped"' in output
    moved = yaml.safe_load((zones / "cam1.yaml").read_text())
    for point in moved["lines"][0]["points"]:
        point[0] += 30.0
    (tmp_path / "zones").mkdir()
    (tmp_path / "zones" / "cam1.yaml").write_text(yaml.safe_dump(moved))
    reanalysed, output = probe(*args, "--zones", str(tmp_path / "zones"))
    assert reanalysed == {"exit": 0, "torch": False, "onnx": False, "alembic": False}, output
    assert '"status": "re-analysed"' in output
    redetected, output = probe(*args, "--zones", str(tmp_path / "zones"), "--conf", "0.4")
    assert redetected["exit"] == 0 and '"status": "done"' in output, output  # a tracker setting: detected again
    if not cpu_has_bf16():  # on ONNX Runtime, from the graph the first run left in the cache: torch still unloaded
        assert not redetected["torch"] and not redetected["onnx"], output


def test_truncated_weights_are_refused_up_front_without_torch(clip, tmp_path):
    videos, _, zones = clip
    db = tmp_path / "t.duckdb"
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--quiet"]
    first = CliRunner().invoke(main, [*args, "--weights", str(DEMO_WEIGHTS)])
    assert first.exit_code == 0, first.output
    before = db.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(DEMO_WEIGHTS.read_bytes()[:100_000])
    refused, output = probe(*args, "--weights", str(truncated))
    assert refused == {"exit": 2, "torch": False, "onnx": False, "alembic": False}, output
    (line,) = output.strip().splitlines()
    assert line.startswith("error: ") and "detector.weights" in line and "truncated" in line, line
    assert db.read_bytes() == before


def test_without_a_terminal_each_video_is_a_start_and_an_end_line(clip, tmp_path):
    videos, dets, zones = clip
    db = tmp_path / "t.duckdb"
    args = ["process", str(videos), "--db", str(db), "--zones", str(zones), "--detections", str(dets), "--json"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.stderr
    assert "\r" not in result.stderr and "\r" not in result.stdout
    json.loads(result.stdout)  # --json: stdout stays one JSON document
    name = str(next(videos.iterdir()))
    lines = [line for line in result.stderr.splitlines() if name in line]
    assert len(lines) == 2, result.stderr
    assert lines[0] == f"{name}: started (detect and track)"
    frames, tracks = json.loads(result.stdout)["videos"][0]["frames"], json.loads(result.stdout)["videos"][0]["tracks"]
    assert lines[1].startswith(f"[1/1] {name}: done, {frames} frames, {tracks} tracks, "), lines[1]
    again = CliRunner().invoke(main, args)
    assert again.stderr.splitlines()[-1].startswith(f"[1/1] {name}: skipped (done before"), again.stderr
    skipped = json.loads(again.stdout)["videos"][0]
    assert (skipped["status"], skipped["tracks"], skipped["frames"]) == ("skipped", None, None)  # not 0: not tracked


def test_line_progress_says_where_a_long_video_is_once_a_minute(capsys):
    now = [0.0]
    bar = LineProgress(1000, "c010.mp4", "frame", clock=lambda: now[0])
    for _ in range(100):
        now[0] += 5.0
        bar.update(8)
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 8  # 500 s: a line at 60, 120, ... 480 s
    assert lines[0] == "c010.mp4: 10% (96/1000 frames) after 60 s, 1.6 frames/s"


def test_the_revisions_read_from_the_version_files_are_alembics():
    from alembic.script import ScriptDirectory

    from app.store import migrate

    scripts = ScriptDirectory.from_config(migrate.alembic_config())
    assert migrate.head_revision() == scripts.get_current_head()
    assert migrate.known_revisions() == {script.revision for script in scripts.walk_revisions()}
