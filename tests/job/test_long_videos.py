"""A video stored window by window (``tracker.refine_window_s``): the same rows as in one piece."""

from __future__ import annotations

import shutil
from datetime import datetime
from pathlib import Path

import duckdb
from click.testing import CliRunner

from app.cli import main
from app.config import load_job
from app.job.video_pipeline import DetectorSource, analyse_video
from app.video.reader import probe
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

TABLES = ("tracks", "track_points", "line_crossings", "zone_visits", "movements")


def _scene(root: Path):
    start = datetime(2026, 3, 2, 8)
    files = render_scene(SceneSpec(duration_s=20, seed=11), root / "videos", camera="cam1", start=start)
    dets = root / "dets"
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.15, jitter_px=2.0, seed=2)
    zones = root / "zones"
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam1.yaml")
    return files, dets, zones


def test_a_video_in_windows_stores_the_rows_of_one_piece(tmp_path) -> None:
    files, dets, zones = _scene(tmp_path)
    job = tmp_path / "windows.toml"
    job.write_text("[tracker]\nrefine_window_s = 1.5\n")
    config = load_job(job, {"detector": {"detections_dir": str(dets)}})
    parts = []
    analyse_video(
        probe(files.video),
        DetectorSource(config).for_video(files.video),
        config,
        None,
        sink=lambda points, summary, events: parts.append(len(summary)),
    )
    assert len(parts) >= 3 and sum(parts) > 10  # tracks went to the shard in several windows

    snapshots = []
    for name, extra in (("one.duckdb", []), ("windows.duckdb", ["--job", str(job)])):
        db = tmp_path / name
        args = ["process", str(files.video.parent), "--db", str(db), "--zones", str(zones), "--detections", str(dets)]
        result = CliRunner().invoke(main, [*args, "--quiet", *extra])
        assert result.exit_code == 0, result.output
        with duckdb.connect(str(db), read_only=True) as con:
            snapshots.append({t: con.sql(f"SELECT * FROM {t} ORDER BY ALL").fetchall() for t in TABLES})
    assert len(snapshots[0]["track_points"]) > 1000 and snapshots[0]["line_crossings"]
    assert snapshots[1] == snapshots[0]
