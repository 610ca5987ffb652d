"""labels import|export: the page's track labels as CSV ``video,track_id,class``, round trip, and bad rows refused
naming the row and the column with nothing stored."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import pytest
from report.report_builders import START, tracks_moving_down, video_record

from app.audit.labels_csv import export_labels, import_labels
from app.errors import InputFormatError
from app.store import Database, manifest, results
from app.store import labels as label_store
from app.store.schema import track_labels

C010, C020 = 379997678894529555, 746700511252709428
WHEN = datetime(2024, 6, 1)


def _labels(db: Database) -> dict[tuple[int, int], tuple[str, str, int, int]]:
    with db.transaction() as c:
        rows = c.execute(track_labels.select()).mappings().all()
    return {
        (r["video_id"], r["track_id"]): (r["label"], r["labelled_by"], r["first_frame"], r["last_frame"]) for r in rows
    }


def test_export_then_import_gives_the_same_labels(audit_db: Database, tmp_path: Path) -> None:
    with audit_db.transaction() as c:
        for video_id, track_id, label in ((C010, 1, "car"), (C010, 3, "van"), (C020, 1, "skip")):
            assert label_store.set_label(c, video_id, track_id, label, "page", WHEN)
    out = tmp_path / "labels.csv"
    assert export_labels(audit_db.path, out) == 3
    assert out.read_text().splitlines() == [
        "video,track_id,class,labelled_by",
        "/videos/c010_a.mp4,1,car,page",
        "/videos/c010_a.mp4,3,van,page",
        "/videos/c020_a.mp4,1,skip,page",
    ]
    before = _labels(audit_db)
    audit_db.run(lambda c: c.execute(track_labels.delete()))
    assert import_labels(audit_db.path, out, "ana") == 3
    after = _labels(audit_db)
    assert after == before  # who made them (page) travels with the labels
    assert after[(C010, 3)][2:] == (10, 29)  # the track's extent, as the page stores it
    out.write_text("video,track_id,class\n/videos/c010_a.mp4,1,van\n")  # no labelled_by: the importing user
    assert import_labels(audit_db.path, out, "ana") == 1
    assert _labels(audit_db)[(C010, 1)][:2] == ("van", "ana")
    out.write_text("video,track_id,class\n")
    with pytest.raises(InputFormatError, match="no rows under the header"):
        import_labels(audit_db.path, out, "ana")


def test_a_file_name_stands_for_the_video_and_a_label_replaces_the_old_one(audit_db: Database, tmp_path: Path) -> None:
    with audit_db.transaction() as c:
        label_store.set_label(c, C010, 2, "car", "page", WHEN)
    path = tmp_path / "labels.csv"
    path.write_text("Video,Track_ID,Class\nc010_a.mp4,2,Bus\n\n")
    assert import_labels(audit_db.path, path, "ana") == 1
    assert _labels(audit_db)[(C010, 2)][:2] == ("bus", "ana")
    path.write_text("video;track_id;class\r\nc010_a.mp4;2;van\r\n")  # a spreadsheet's semicolons
    assert import_labels(audit_db.path, path, "ana") == 1
    assert _labels(audit_db)[(C010, 2)][:2] == ("van", "ana")


GOOD = "/videos/c010_a.mp4,1,car"
BAD_ROWS = {
    "unknown video": ("elsewhere.mp4,1,car", "row 3, column video"),
    "unknown track": ("/videos/c010_a.mp4,99,car", "row 3, column track_id"),
    "track id not a number": ("/videos/c010_a.mp4,one,car", "row 3, column track_id"),
    "unknown class": ("/videos/c010_a.mp4,2,lorry", "row 3, column class"),
    "empty class": ("/videos/c010_a.mp4,2,", "row 3, column class"),
    "a track twice": ("c010_a.mp4,1,van", "row 3, column track_id"),
    "a cell past the header": ("/videos/c010_a.mp4,2,car,van", "row 3, column 4"),
}


@pytest.mark.parametrize("case", list(BAD_ROWS))
def test_a_bad_row_is_refused_naming_row_and_column_and_nothing_is_stored(
    audit_db: Database, tmp_path: Path, case: str
) -> None:
    row, where = BAD_ROWS[case]
    path = tmp_path / "labels.csv"
    path.write_text(f"video,track_id,class\n{GOOD}\n{row}\n")
    with pytest.raises(InputFormatError) as caught:
        import_labels(audit_db.path, path, "ana")
    assert str(caught.value).startswith(f"{path} {where}: ")
    assert _labels(audit_db) == {}


def test_a_missing_column_and_a_shared_file_name_are_refused(audit_db: Database, tmp_path: Path) -> None:
    path = tmp_path / "labels.csv"
    path.write_text("video,track\nc010_a.mp4,1\n")
    with pytest.raises(InputFormatError, match=r"row 1, column track_id: missing from the header"):
        import_labels(audit_db.path, path, "ana")
    run_id = audit_db.run(manifest.begin_run, ["test"], "{}", "0")
    copy = video_record("c010_a.mp4", "c010", START, 60.0, path="/archive/c010_a.mp4", sha256="f" * 64)
    audit_db.run(results.write_video_result, copy, *tracks_moving_down(1), {}, run_id)
    path.write_text("video,track_id,class\nc010_a.mp4,1,car\n")
    with pytest.raises(InputFormatError, match=r"row 2, column video: 2 processed videos are named 'c010_a.mp4'"):
        import_labels(audit_db.path, path, "ana")
    path.write_text("video,track_id,class\n/archive/c010_a.mp4,1,car\n")
    assert import_labels(audit_db.path, path, "ana") == 1
