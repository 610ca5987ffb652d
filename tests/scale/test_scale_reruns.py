"""A rerun over many unchanged videos: their stored states are read ahead in one transaction, not two each (a
DuckDB connection costs about 17 ms to open, so a thousand unchanged files paid a minute), and never older than
``KNOWN_FOR_S`` when a video is skipped on them."""

from __future__ import annotations

from contextlib import contextmanager

import sqlalchemy as sa
from rel_support import Archive

import app.job.driver as driver
from app.config import load_job
from app.job.driver import process_videos
from app.store.database import Database
from app.store.schema import videos


def _run(archive: Archive, db, on_outcome=None):
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    return process_videos(load_job(None, overrides), [archive.videos], ["test"], progress=False, on_outcome=on_outcome)


def _count_transactions(monkeypatch) -> list[int]:
    count = [0]
    opened = Database.transaction

    @contextmanager
    def counted(self, create=False):
        count[0] += 1
        with opened(self, create) as connection:
            yield connection

    monkeypatch.setattr(Database, "transaction", counted)
    return count


def test_a_rerun_of_unchanged_videos_reads_their_states_in_one_transaction(scale_archive, tmp_path, monkeypatch):
    db = tmp_path / "db.duckdb"
    assert _run(scale_archive, db).count("done") == 4
    count = _count_transactions(monkeypatch)
    again = _run(scale_archive, db)
    assert again.exit_code == 0 and again.count("skipped") == 4
    # schema check, dead-run clean-up, begin, the model decision, the states of all four, finish: 6
    assert count[0] == 6, count[0]
    monkeypatch.setattr(driver, "KNOWN_FOR_S", -1.0)  # every state read afresh: one transaction a video more
    count[0] = 0
    assert _run(scale_archive, db).count("skipped") == 4
    assert count[0] == 6 + 3, count[0]


def test_a_video_failed_by_another_run_meanwhile_is_not_skipped_on_the_old_state(scale_archive, tmp_path, monkeypatch):
    db = tmp_path / "db.duckdb"
    first = _run(scale_archive, db)
    order = [outcome.video.video_id for outcome in first.outcomes]

    def fail_the_next(outcome) -> None:
        # What another run does between two of this run's videos: it took the next one over and failed it.
        if outcome.video.video_id == order[0]:
            with Database(db).transaction() as connection:
                connection.execute(
                    videos.update().where(videos.c.video_id == order[1]).values(status="failed", error="elsewhere")
                )

    monkeypatch.setattr(driver, "KNOWN_FOR_S", 0.0)
    again = _run(scale_archive, db, on_outcome=fail_the_next)
    statuses = {outcome.video.video_id: str(outcome.status) for outcome in again.outcomes}
    assert statuses == {order[0]: "skipped", order[1]: "done", order[2]: "skipped", order[3]: "skipped"}
    with Database(db).transaction() as connection:
        assert connection.execute(sa.select(videos.c.status).where(videos.c.video_id == order[1])).scalar() == "done"
