"""``db prune``: old track points go, tracks and events stay, in one transaction (a SIGKILL leaves the file as it
was before or as it is after); a pruned video refuses re-analysis and a new result clears the mark."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from datetime import datetime, timedelta
from pathlib import Path

import pytest
from click.testing import CliRunner
from store_builders import count, make_events, make_result, make_video

from app.camera_file import parse_zones
from app.cli import main
from app.config import AnalyticsConfig
from app.job.reanalysis import PointsPrunedError, reanalyse_video
from app.store import Database, queries, results
from app.store.prune import prune_points

OLD, NEW = datetime(2024, 5, 6, 7), datetime(2024, 6, 6, 7)
CUTOFF = datetime(2024, 6, 1)


def _archive(db: Database, n_tracks: int = 6, points_per_track: int = 5) -> tuple[int, int]:
    """An old and a new video with points and events; returns their video ids."""
    ids = []
    for name, when in (("old.mp4", OLD), ("new.mp4", NEW)):
        video = make_video(name, recorded_at=when)
        summary, points = make_result(n_tracks, points_per_track)
        db.run(results.write_video_result, video, summary, points, make_events(when), 1)
        ids.append(video.video_id)
    return ids[0], ids[1]


def _state(db: Database) -> dict[str, int]:
    return {
        "points": count(db, "SELECT count(*) FROM track_points"),
        "tracks": count(db, "SELECT count(*) FROM tracks"),
        "crossings": count(db, "SELECT count(*) FROM line_crossings"),
        "pruned": count(db, "SELECT count(*) FROM videos WHERE points_pruned_at IS NOT NULL"),
    }


def test_prune_deletes_old_points_and_keeps_tracks_and_events(db: Database) -> None:
    old, new = _archive(db)
    before = _state(db)
    dry = db.run(prune_points, CUTOFF, True)
    assert (dry.videos, dry.points, dry.first_recorded) == (1, 30, OLD)
    assert _state(db) == before
    pruned = db.run(prune_points, CUTOFF)
    assert (pruned.videos, pruned.points) == (1, 30)
    assert count(db, "SELECT count(*) FROM track_points WHERE video_id = :v", v=old) == 0
    assert count(db, "SELECT count(*) FROM track_points WHERE video_id = :v", v=new) == 30
    assert _state(db) == dict(before, points=30, pruned=1)
    assert db.run(prune_points, CUTOFF).videos == 0  # nothing left to prune
    assert db.run(queries.stored_video, old)["points_pruned_at"] is not None
    assert db.run(queries.stored_video, new)["points_pruned_at"] is None


def test_a_video_whose_tracks_end_after_the_date_keeps_its_points(db: Database) -> None:
    _archive(db)
    # the old video's last track ends 0.9 s after it starts: a cut-off before that prunes nothing
    assert db.run(prune_points, OLD + timedelta(seconds=0.9)).videos == 0
    assert db.run(prune_points, OLD + timedelta(seconds=0.91)).videos == 1


def test_pruned_video_refuses_reanalysis_and_a_new_result_clears_the_mark(db: Database) -> None:
    old, _ = _archive(db)
    db.run(prune_points, CUTOFF)
    zones = parse_zones(
        {
            "camera": "c010",
            "frame_size": [1920, 1080],
            "lines": [{"id": "l", "points": [[0, 500], [1920, 500]], "directions": ["a", "b"]}],
        }
    )
    crossings = count(db, "SELECT count(*) FROM line_crossings WHERE video_id = :v", v=old)
    with pytest.raises(PointsPrunedError, match="db prune"):
        reanalyse_video(db, old, zones, AnalyticsConfig())
    assert count(db, "SELECT count(*) FROM line_crossings WHERE video_id = :v", v=old) == crossings == 2
    summary, points = make_result(6, 5)
    db.run(results.write_video_result, make_video("old.mp4", recorded_at=OLD), summary, points, make_events(OLD), 2)
    assert db.run(queries.stored_video, old)["points_pruned_at"] is None
    assert reanalyse_video(db, old, zones, AnalyticsConfig()) is not None


def test_analyze_names_a_renamed_line_that_only_pruned_videos_still_count(db: Database, tmp_path: Path) -> None:
    """A pruned video keeps its crossings of line main_road, which a camera-file edit renamed: analyze cannot move
    them, and the reports then list both lines, the new one empty; it said only "skipped" per video."""
    _archive(db)
    db.run(prune_points, CUTOFF)
    zones = tmp_path / "zones"
    zones.mkdir()
    (zones / "c010.yaml").write_text(
        "camera: c010\nframe_size: [1920, 1080]\nlines:\n"
        "  - {id: renamed, points: [[0, 500], [1920, 500]], directions: [a, b]}\n"
    )
    out = CliRunner().invoke(main, ["analyze", "--db", str(db.path), "--zones", str(zones), "--quiet"])
    assert out.exit_code == 0, out.output
    assert (
        "note: camera c010: 2 crossing(s) of 1 pruned video(s) stay on line 'main_road', which its camera file no "
        "longer has" in out.output
    )


def test_db_prune_command(db: Database) -> None:
    _archive(db)
    dry = CliRunner().invoke(main, ["db", "prune", "--points-before", "2024-06-01", "--db", str(db.path), "--dry-run"])
    assert dry.exit_code == 0 and "would delete 30 track points of 1 video(s)" in dry.output, dry.output
    out = CliRunner().invoke(main, ["db", "prune", "--points-before", "2024-06-01", "--db", str(db.path)])
    assert out.exit_code == 0 and "deleted 30 track points of 1 video(s)" in out.output, out.output
    assert "can no longer be re-analysed" in out.output
    status = CliRunner().invoke(main, ["db", "status", "--db", str(db.path)])
    assert "of the done, 1 has its track points pruned (`db prune`): their events are kept" in status.output
    bad = CliRunner().invoke(main, ["db", "prune", "--points-before", "June", "--db", str(db.path)])
    assert bad.exit_code == 2 and bad.output.strip().splitlines() == [
        "error: --points-before: 'June' is not an ISO 8601 date or date/time"
    ]


KILLED_PRUNE = """
import sys, time
from datetime import datetime
import sqlalchemy as sa
from app.store import Database
from app.store.prune import prune_points

db = Database(sys.argv[1])
stage = sys.argv[2]
with db.transaction() as connection:
    if stage == "during":
        execute = connection.execute
        def announced(statement, *args, **kwargs):
            if getattr(statement, "is_delete", False):
                print("deleting", flush=True)
            return execute(statement, *args, **kwargs)
        connection.execute = announced
    prune_points(connection, datetime(2024, 6, 1))
    print("deleted", flush=True)
    if stage == "before-commit":
        time.sleep(60)
"""


@pytest.mark.parametrize("stage", ["during", "before-commit"])
def test_prune_killed_midway_leaves_the_file_as_before_or_after(tmp_path: Path, stage: str) -> None:
    db = Database(tmp_path / "t.duckdb", lock_timeout_s=30)
    db.ensure_schema()
    _archive(db, n_tracks=2000, points_per_track=400)  # 800,000 points each: a delete that takes a while
    before = _state(db)
    after = dict(before, points=800_000, pruned=1)
    script = tmp_path / "prune.py"
    script.write_text(textwrap.dedent(KILLED_PRUNE))
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    child = subprocess.Popen([sys.executable, str(script), str(db.path), stage], stdout=subprocess.PIPE, text=True,
                             env=env)  # fmt: skip
    wait_for = "deleting" if stage == "during" else "deleted"
    for line in child.stdout:
        if line.strip() == wait_for:
            break
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    state = _state(db)
    assert state in (before, after), state
    if stage == "before-commit":
        assert state == before  # killed inside the open transaction: nothing of it stays
    # whatever the moment, the file stays usable and a new prune completes it
    assert db.run(prune_points, CUTOFF).points == (800_000 if state == before else 0)
    assert _state(db) == after
