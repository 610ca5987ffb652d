"""track_labels: a label belongs to the track it was made on, survives reruns only while that track is the same."""

from __future__ import annotations

from datetime import datetime

import pytest
from store_builders import make_result, make_video

from app.store import Database, manifest, report_queries, results, reviews
from app.store import labels as label_store
from app.store.schema import line_crossings

WHEN = datetime(2024, 5, 7, 9, 30)


def _stored(db: Database, n_tracks: int = 4, points_per_track: int = 5):
    video = make_video()
    summary, points = make_result(n_tracks=n_tracks, points_per_track=points_per_track)
    db.run(results.write_video_result, video, summary, points, {}, run_id=1)
    db.run(lambda c: c.exec_driver_sql(f"UPDATE videos SET status = 'done' WHERE video_id = {video.video_id}"))
    return video


def test_labels_land_replace_and_refuse_unknown_tracks(db: Database) -> None:
    video = _stored(db)
    with db.transaction() as c:
        assert label_store.set_label(c, video.video_id, 2, "van", "ana", WHEN)
        assert label_store.set_label(c, video.video_id, 2, "truck", "ben", WHEN)
        assert not label_store.set_label(c, video.video_id, 99, "van", "ana", WHEN)
        with pytest.raises(ValueError, match="label 'lorry'"):
            label_store.set_label(c, video.video_id, 1, "lorry", "ana", WHEN)
        assert label_store.set_label(c, video.video_id, 3, "skip", "ana", WHEN)
    rows = db.run(label_store.labelled_tracks)
    assert [(r["track_id"], r["label"]) for r in rows] == [(2, "truck")]  # skip is not trainable
    total, cards = db.run(label_store.track_cards, labelled="labelled")
    assert total == 2 and {c["track_id"]: c["label"] for c in cards} == {2: "truck", 3: "skip"}
    assert db.run(label_store.track_cards, labelled="unlabelled")[0] == 2


def test_a_label_stops_counting_when_a_rerun_gives_its_track_id_to_another_vehicle(db: Database) -> None:
    video = _stored(db)
    with db.transaction() as c:
        label_store.set_label(c, video.video_id, 2, "van", "ana", WHEN)
    summary, points = make_result(n_tracks=4, points_per_track=7)  # same ids, other extents
    db.run(results.write_video_result, video, summary, points, {}, run_id=2)
    db.run(lambda c: c.exec_driver_sql(f"UPDATE videos SET status = 'done' WHERE video_id = {video.video_id}"))
    assert db.run(label_store.labelled_tracks) == []
    assert db.run(label_store.track_cards, labelled="labelled")[0] == 0


def test_track_classes_are_set_without_touching_the_points(db: Database) -> None:
    video = _stored(db)
    before = db.run(results.read_track_points, video.video_id)
    db.run(label_store.set_track_classes, video.video_id, {1: "van", 3: "van", 4: "bus"})
    summary = db.run(results.read_track_summary, video.video_id)
    assert dict(zip(summary.track_id.tolist(), summary.cls.tolist()))[1] == 3  # van
    assert summary.cls[summary.track_id == 4].tolist() == [1]  # bus
    after = db.run(results.read_track_points, video.video_id)
    assert (after.cls == before.cls).all() and (after.xyxy == before.xyxy).all()


def test_a_video_being_detected_again_stays_on_the_pages_as_in_the_reports(db: Database) -> None:
    """A reprocess keeps a video's previous rows, counted by the reports, until the new ones replace them: the
    review and labelling pages (and the labels they export) showed only done videos, so its crossings vanished
    from the page for as long as it ran."""
    video = _stored(db)
    with db.transaction() as c:
        label_store.set_label(c, video.video_id, 2, "van", "ana", WHEN)
        c.execute(
            line_crossings.insert().values(
                video_id=video.video_id,
                track_id=2,
                line_id="north",
                direction="in",
                frame=3,
                ts=WHEN,
                **{"class": "car"},
            )
        )
    new = make_video("c011_20240506T070000.mp4", camera_id="c011")
    db.run(manifest.claim_video, new, 2, False, lambda pid, host: True)  # a new video, nothing stored yet
    db.run(manifest.claim_video, video, 2, True, lambda pid, host: True)  # --force: detected again
    statuses = dict(db.run(lambda c: c.exec_driver_sql("SELECT camera_id, status FROM videos").all()))
    assert statuses == {"c010": "processing", "c011": "processing"}
    assert [v["video_id"] for v in db.run(label_store.video_rows)] == [video.video_id]
    assert db.run(label_store.filter_options)["cameras"] == ["c010"]
    assert db.run(label_store.track_cards)[0] == 4
    assert db.run(label_store.track_boxes, video.video_id, 2) is not None
    assert [(r["track_id"], r["label"]) for r in db.run(label_store.labelled_tracks)] == [(2, "van")]
    assert db.run(reviews.review_filters)["cameras"] == ["c010"]
    total, cards = db.run(reviews.crossing_cards)
    assert total == 1 and cards[0]["line_id"] == "north"
    assert [r["video_id"] for r in db.run(report_queries.camera_videos)] == [video.video_id]
