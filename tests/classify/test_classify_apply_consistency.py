"""`classify apply` writes a video's classes and its events in one transaction, and never puts classes computed
from old tracks on the new tracks of a video another run re-detected meanwhile."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from app import STORED_CLASS_NAMES
from app.config import AnalyticsConfig
from app.job import reanalysis
from app.job.reclassify import apply_classifier
from app.store.database import Database
from tests.classify.scene_db import SceneDatabase, scene_database

VAN = STORED_CLASS_NAMES.index("van")


@pytest.fixture(scope="module")
def short_scene(tmp_path_factory) -> SceneDatabase:
    return scene_database(tmp_path_factory.mktemp("apply_scene"), duration_s=6.0, seed=11)


class AllVans:
    """A classifier sure that every track is a van; ``before_answer`` runs before each answer."""

    trained_tracks: frozenset[tuple[int, int]] = frozenset()  # learnt from no label of these databases

    def __init__(self, before_answer=lambda call: None) -> None:
        self.calls: list[list[int]] = []
        self.before_answer = before_answer

    def classify_video(self, path, video_id, points, summary, frame_size, min_confidence) -> np.ndarray:
        self.calls.append(sorted(int(t) for t in summary.track_id))
        self.before_answer(len(self.calls))
        return np.full(len(summary.cls), VAN)


def _copy(scene: SceneDatabase, tmp_path: Path) -> Database:
    database = tmp_path / "traffic.duckdb"
    database.write_bytes(scene.database.read_bytes())
    return Database(database)


def _classes(db: Database) -> dict[str, list[str]]:
    with db.transaction() as connection:
        tracks = [r[0] for r in connection.exec_driver_sql('SELECT "class" FROM tracks ORDER BY track_id')]
        crossings = [r[0] for r in connection.exec_driver_sql('SELECT "class" FROM line_crossings ORDER BY ALL')]
    return {"tracks": tracks, "crossings": crossings}


def test_apply_leaves_classes_untouched_when_its_events_cannot_be_written(short_scene, tmp_path, monkeypatch):
    db = _copy(short_scene, tmp_path)
    before = _classes(db)
    assert before["crossings"] and "van" not in before["tracks"]

    def killed(*args, **kwargs):
        raise RuntimeError("killed between the classes and the events")

    monkeypatch.setattr(reanalysis, "compute_events", killed)
    with pytest.raises(RuntimeError, match="killed"):
        apply_classifier(db.path, AllVans(), None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    assert _classes(db) == before  # neither the classes nor the events: the video is as it was


def test_apply_racing_a_redetection_classes_the_new_tracks_not_the_old(short_scene, tmp_path):
    db = _copy(short_scene, tmp_path)

    def redetected(call: int) -> None:  # another run stores new tracks of the video while it is being classified
        if call == 1:
            with db.transaction() as connection:
                for table in ("track_points", "tracks"):
                    connection.exec_driver_sql(f"DELETE FROM {table} WHERE track_id % 2 = 0")
                connection.exec_driver_sql("UPDATE videos SET processed_at = processed_at + INTERVAL 1 SECOND")

    classifier = AllVans(redetected)
    [applied] = apply_classifier(db.path, classifier, None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    with db.transaction() as connection:
        now = sorted(r[0] for r in connection.exec_driver_sql("SELECT track_id FROM tracks"))
    assert len(classifier.calls) == 2 and classifier.calls[1] == now  # classified again, from the new tracks
    assert applied.status == "done" and applied.changed == len(now) == sum(applied.classes_after.values())
    assert set(_classes(db)["tracks"]) == {"van"}


def test_apply_skips_a_video_whose_tracks_keep_changing_and_says_why(short_scene, tmp_path):
    db = _copy(short_scene, tmp_path)
    before = _classes(db)

    def redetected(call: int) -> None:
        with db.transaction() as connection:
            connection.exec_driver_sql("UPDATE videos SET processed_at = processed_at + INTERVAL 1 SECOND")

    [applied] = apply_classifier(db.path, AllVans(redetected), None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    assert applied.status == "skipped" and applied.changed == 0 and "tracks changed" in applied.error
    assert _classes(db) == before


class Unsure:
    """A classifier sure of nothing: every track keeps the class it is handed (the detector's vote)."""

    trained_tracks: frozenset[tuple[int, int]] = frozenset()

    def classify_video(self, path, video_id, points, summary, frame_size, min_confidence) -> np.ndarray:
        return summary.cls.copy()


def test_a_second_apply_starts_from_the_detectors_classes_not_the_first_applys(short_scene, tmp_path):
    """A retrained model that is unsure of a track gives it the detector's class back, so it can undo what an
    earlier model got wrong; before, the earlier apply's class stayed."""
    db = _copy(short_scene, tmp_path)
    before = _classes(db)
    apply_classifier(db.path, AllVans(), None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    assert set(_classes(db)["tracks"]) == {"van"}
    (undone,) = apply_classifier(db.path, Unsure(), None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    assert _classes(db) == before
    assert "van" not in before["tracks"] and undone.changed == len(before["tracks"])
    assert undone.classes_after == dict(Counter(before["tracks"]))


def test_a_track_a_person_labelled_keeps_its_label_whatever_the_classifier_says(short_scene, tmp_path):
    """The label is what the vehicle is: it counts so whether or not the classifier learnt from it (a track held
    out of training used to be re-classed against its label); ``other`` names no counted class and is left."""
    from datetime import datetime

    from app.store import labels

    db = _copy(short_scene, tmp_path)
    with db.transaction() as connection:
        (video_id,) = connection.exec_driver_sql("SELECT video_id FROM videos").one()
        first, second = (r[0] for r in connection.exec_driver_sql("SELECT track_id FROM tracks ORDER BY 1 LIMIT 2"))
    db.run(labels.set_label, video_id, first, "car", "me", datetime(2026, 3, 3))
    db.run(labels.set_label, video_id, second, "other", "me", datetime(2026, 3, 3))
    apply_classifier(db.path, AllVans(), None, short_scene.zones_dir, AnalyticsConfig(), 0.7)
    with db.transaction() as connection:
        classes = dict(connection.exec_driver_sql('SELECT track_id, "class" FROM tracks').fetchall())
    assert classes.pop(first) == "car"
    assert set(classes.values()) == {"van"}
