"""Reports of videos whose track points `db prune` deleted: render refuses in one line, the summary says so."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import pytest

from app.errors import DatabaseError
from app.report import render_video, write_html
from app.store import Database
from app.store.prune import prune_points
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

from .report_builders import build_database, store_scene

AFTER_EVERYTHING = datetime(2100, 1, 1)


def test_render_of_a_pruned_video_names_the_prune_instead_of_drawing_nothing(tmp_path: Path) -> None:
    spec = SceneSpec(duration_s=2.0, fps=10.0, seed=5, arrivals_per_min=80)
    scene = render_scene(spec, tmp_path / "scene")
    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    store_scene(db, scene, spec)
    with db.transaction() as connection:
        assert prune_points(connection, AFTER_EVERYTHING).videos == 1
    with pytest.raises(DatabaseError, match=r"track points were deleted by `db prune` on \d{4}-\d\d-\d\d"):
        render_video(scene.video, db, tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists()


def test_the_summary_says_how_many_videos_have_no_points_left_to_draw(tmp_path: Path) -> None:
    db = build_database(tmp_path / "traffic.duckdb")
    before = write_html(db.path, tmp_path / "before.html", "summary", camera="c010").read_text()
    assert "no track points left to draw" not in before
    with db.transaction() as connection:
        prune_points(connection, AFTER_EVERYTHING)
    after = write_html(db.path, tmp_path / "after.html", "summary", camera="c010").read_text()
    assert "of its" in after and "videos have no track points left to draw (`db prune`)." in after
