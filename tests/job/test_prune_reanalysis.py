"""After ``db prune``, a camera-file change re-analyses the videos that still have their points and skips, with a
one-line reason, the pruned one (its events stay as they were, never emptied); ``process --force`` re-detects it."""

from __future__ import annotations

import duckdb
from click.testing import CliRunner
from test_reanalysis import archive, moved_line, run  # noqa: F401 - archive is the module's fixture

from app.cli import main


def _events_by_video(db) -> dict[int, list[tuple]]:
    with duckdb.connect(str(db), read_only=True) as con:
        rows = con.sql("SELECT video_id, track_id, line_id, direction, frame FROM line_crossings ORDER BY ALL")
        out: dict[int, list[tuple]] = {}
        for row in rows.fetchall():
            out.setdefault(row[0], []).append(row[1:])
        return out


def _pruned(db) -> dict[str, bool]:
    with duckdb.connect(str(db), read_only=True) as con:
        rows = con.sql("SELECT path, points_pruned_at IS NOT NULL FROM videos").fetchall()
    return {path.rsplit("/", 1)[-1]: flag for path, flag in rows}


def test_reanalysis_skips_a_pruned_video_and_force_redetects_it(tmp_path, archive):  # noqa: F811
    db = tmp_path / "t.duckdb"
    assert run(db, archive).exit_code == 0
    pruned = CliRunner().invoke(main, ["db", "prune", "--points-before", "2026-03-02T08:30", "--db", str(db)])
    assert pruned.exit_code == 0 and "of 1 video(s)" in pruned.output, pruned.output
    (first,) = [name for name, flag in _pruned(db).items() if flag]
    before = _events_by_video(db)
    with duckdb.connect(str(db), read_only=True) as con:
        first_id = con.execute("SELECT video_id FROM videos WHERE path LIKE ?", [f"%{first}"]).fetchone()[0]
    assert before[first_id]

    new_zones = moved_line(archive[2], tmp_path, 40.0)
    second = run(db, archive, new_zones)
    assert second.exit_code == 0, second.output
    statuses = [line.split()[1] for line in second.output.splitlines() if line.startswith("cam1_")]
    assert sorted(statuses) == ["re-analysed", "re-analysed", "skipped"], second.output
    assert f"{first}: its track points were deleted by `db prune`" in second.output
    after = _events_by_video(db)
    assert after[first_id] == before[first_id]  # kept, not emptied
    assert any(after[v] != before[v] for v in before if v != first_id)  # the others did move with the line

    analyzed = CliRunner().invoke(main, ["analyze", "--db", str(db), "--zones", str(new_zones), "--quiet"])
    assert analyzed.exit_code == 0 and "2 video(s) re-analysed, 1 skipped" in analyzed.output, analyzed.output
    assert "skipped: " in analyzed.output and "db prune" in analyzed.output

    forced = run(db, archive, new_zones, "--force")
    statuses = [line.split()[1] for line in forced.output.splitlines() if line.startswith("cam1_")]
    assert forced.exit_code == 0 and statuses == ["done"] * 3, forced.output
    assert not any(_pruned(db).values())
