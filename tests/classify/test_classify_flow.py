"""Labelled tracks -> `classify train` -> `classify eval` -> `classify apply` / `process --type-classifier`: vans
appear in the stored tracks, events and flows without re-detection."""

from __future__ import annotations

import csv
import json
import re

import duckdb
from click.testing import CliRunner

from app.cli import main


def _query(database, sql):
    connection = duckdb.connect(str(database), read_only=True)
    try:
        return connection.execute(sql).fetchall()
    finally:
        connection.close()


def _cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_train_prints_the_held_out_confusion_matrix(trained):
    out = trained.train_output
    assert "held-out tracks" in out and "label \\ predicted" in out and "precision  recall" in out
    assert trained.model.is_file()
    first = re.match(
        r"trained on (\d+) tracks, (\d+) more held out to score it \(\d+ crops of these (\d+) tracks\)", out
    )
    assert first is not None and int(first[1]) + int(first[2]) == int(first[3]) and int(first[2]) > 0, out


def test_eval_on_every_labelled_track(trained):
    result = _cli(
        "classify", "eval", "--db", trained.scene.database, "--model", trained.model, "--all-labelled", "--json"
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    truth = [name for tracks in trained.scene.truth.values() for name in tracks.values()]
    assert report["tracks"] == len(truth) and report["classes"] == ["car", "van"]
    assert report["accuracy"] >= 0.85  # mostly tracks it was trained on: a broken net or vote scores ~0.5
    assert report["recall"]["van"] >= 0.8


def test_apply_reclasses_tracks_and_flows_without_redetection(trained, scene_copy, tmp_path):
    database = scene_copy.database
    points_before = _query(database, "SELECT count(*), sum(x1 + y2), string_agg(DISTINCT class) FROM track_points")
    videos_before = _query(database, "SELECT video_id, processed_at, run_id, config_hash FROM videos")
    assert _query(database, "SELECT count(*) FROM line_crossings WHERE class = 'van'") == [(0,)]
    unknown = _cli("classify", "apply", "--db", database, "--model", trained.model, "--zones", scene_copy.zones_dir,
                   "--camera", "nosuch")  # fmt: skip
    assert unknown.exit_code == 2 and "--camera: unknown camera 'nosuch' (the database has" in unknown.output
    result = _cli("classify", "apply", "--db", database, "--model", trained.model, "--zones", scene_copy.zones_dir)
    assert result.exit_code == 0, result.output
    assert "1 of 1 video(s) re-classed" in result.output
    vans = {t for (t,) in _query(database, "SELECT track_id FROM tracks WHERE class = 'van'")}
    true_vans = {t for tracks in scene_copy.truth.values() for t, name in tracks.items() if name == "van"}
    assert len(vans & true_vans) >= 0.8 * len(true_vans) and len(vans - true_vans) <= 1
    crossing_vans = _query(database, "SELECT count(*) FROM line_crossings WHERE class = 'van'")[0][0]
    assert crossing_vans > 0
    assert _query(
        database,
        "SELECT count(*) FROM line_crossings WHERE class <> (SELECT class FROM tracks t WHERE "
        "t.video_id = line_crossings.video_id AND t.track_id = line_crossings.track_id)",
    ) == [(0,)]
    assert (
        _query(database, "SELECT count(*), sum(x1 + y2), string_agg(DISTINCT class) FROM track_points") == points_before
    )
    assert _query(database, "SELECT video_id, processed_at, run_id, config_hash FROM videos") == videos_before
    report = tmp_path / "flows.csv"
    result = _cli("report", "flows", "--db", database, "--out", report)
    assert result.exit_code == 0, result.output
    with report.open() as handle:
        rows = list(csv.DictReader(handle))
    assert sum(int(float(r["van"])) for r in rows) == crossing_vans


def test_process_with_the_type_classifier_stores_vans(trained, tmp_path):
    scene = trained.scene
    database = tmp_path / "fresh.duckdb"
    result = _cli("process", scene.video, "--db", database, "--zones", scene.zones_dir, "--detections",
                  scene.detections_dir, "--type-classifier", trained.model, "--quiet")  # fmt: skip
    assert result.exit_code == 0, result.output
    vans = _query(database, "SELECT count(*) FROM tracks WHERE class = 'van'")[0][0]
    true_vans = sum(name == "van" for tracks in scene.truth.values() for name in tracks.values())
    assert vans >= 0.8 * true_vans
    assert _query(database, "SELECT count(*) FROM line_crossings WHERE class = 'van'")[0][0] > 0
    assert _query(database, "SELECT count(*) FROM track_points WHERE class = 'van'") == [(0,)]  # detections kept
    # the same video and tracker give the same track ids: those the classifier learnt from are recorded with them,
    # as `classify apply` records them, so `report accuracy` leaves their reviews out of the confusion
    from app.classify.checkpoint import read_type_checkpoint

    learnt = {tuple(map(int, key.split(":"))) for key in read_type_checkpoint(trained.model).metadata["trained_tracks"]}
    stored = set(_query(database, "SELECT video_id, track_id FROM tracks"))
    recorded = set(_query(database, "SELECT video_id, track_id FROM classifier_training_tracks"))
    assert recorded == learnt & stored and recorded


def test_train_with_too_few_labels_is_a_one_line_error(classify_scene, tmp_path):
    empty = tmp_path / "empty.duckdb"
    assert _cli("db", "upgrade", "--db", empty).exit_code == 0
    result = _cli("classify", "train", "--db", empty, "--out", tmp_path / "t.pt")
    assert result.exit_code == 2
    assert result.output.count("\n") == 1 and "need at least two labels" in result.output


def test_reviews_of_tracks_the_applied_classifier_learnt_from_leave_the_confusion(trained, scene_copy, tmp_path):
    """A review's class is its track's label; once a classifier trained on it re-classes the track, the counted
    class repeats the review, so the confusion would score the classifier on its own training labels."""
    from datetime import datetime

    from app.classify.checkpoint import read_type_checkpoint
    from app.store import Database
    from app.store.reviews import set_review

    database = scene_copy.database
    metadata = read_type_checkpoint(trained.model).metadata
    learnt = {tuple(map(int, key.split(":"))) for key in metadata["trained_tracks"]}
    held_out = {tuple(map(int, key.split(":"))) for key in metadata["held_out_tracks"]}
    crossings = _query(
        database,
        "SELECT c.video_id, c.track_id, c.line_id, c.frame, t.first_frame, t.last_frame FROM line_crossings c "
        "JOIN tracks t USING (video_id, track_id) ORDER BY c.track_id, c.line_id, c.frame",
    )
    first_learnt = next(c for c in crossings if (c[0], c[1]) in learnt)
    first_other = next(c for c in crossings if (c[0], c[1]) in held_out or (c[0], c[1]) not in learnt)
    result = _cli("classify", "apply", "--db", database, "--model", trained.model, "--zones", scene_copy.zones_dir)
    assert result.exit_code == 0, result.output
    stored = set(_query(database, "SELECT video_id, track_id FROM classifier_training_tracks"))
    assert stored == learnt & set(_query(database, "SELECT video_id, track_id FROM tracks")) and stored
    db = Database(database)
    for video_id, track_id, line_id, frame, first, last in (first_learnt, first_other):
        db.run(set_review, (video_id, track_id, line_id, frame), (first, last), "confirm", None, "ana",
               datetime(2026, 12, 24))  # fmt: skip
    report = _cli("report", "accuracy", "--db", database, "--out", tmp_path / "a.csv", "--json")
    assert report.exit_code == 0, report.output
    payload = json.loads(report.stdout)
    assert payload["params"]["learnt_reviews"] == {"synth": 1}
    assert sum(r["crossings"] for r in payload["confusion"]) == 1  # the other track's review only
    text = _cli("report", "accuracy", "--db", database, "--out", tmp_path / "b.csv")
    assert "1 reviewed crossing is left out of the class confusion: the classifier applied" in text.output
    html = tmp_path / "a.html"
    assert _cli("report", "accuracy", "--db", database, "--out", html).exit_code == 0
    assert "left out of the class confusion" in html.read_text()
