"""`classify apply` skips a video whose track points `db prune` deleted (no crops, no events to recompute) and
leaves its tracks and events as they were."""

from __future__ import annotations

import duckdb
from click.testing import CliRunner

from app.cli import main


def _rows(database, sql):
    with duckdb.connect(str(database), read_only=True) as connection:
        return connection.execute(sql).fetchall()


def test_apply_skips_a_pruned_video(trained, scene_copy):
    database = scene_copy.database
    pruned = CliRunner().invoke(main, ["db", "prune", "--points-before", "2100-01-01", "--db", str(database)])
    assert pruned.exit_code == 0 and "of 1 video(s)" in pruned.output, pruned.output
    tracks, crossings = "SELECT * FROM tracks ORDER BY ALL", "SELECT * FROM line_crossings ORDER BY ALL"
    before = _rows(database, tracks), _rows(database, crossings)
    result = CliRunner().invoke(main, ["classify", "apply", "--db", str(database), "--model", str(trained.model),
                                       "--zones", str(scene_copy.zones_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "skipped" in result.output and "its track points were deleted by `db prune`" in result.output
    assert (_rows(database, tracks), _rows(database, crossings)) == before and before[1]
