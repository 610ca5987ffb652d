"""Track labels as CSV (``traffic-job labels import|export``): the labels the labelling page writes, in and out.

Columns ``video,track_id,class`` (comma, semicolon or tab separated, as :mod:`app.audit.manual_counts` reads):
``video`` is a processed video's stored path (``videos.path``) or its file name
(when no other processed video has that name), ``track_id`` the stored track's id, ``class`` one of
:data:`app.TRACK_LABELS` (car, van, truck, bus, other, skip); an optional ``labelled_by`` (export writes it)
keeps who made each label, else it is the importing user. A label is stored with the track's
extent, as the page stores it (:func:`app.store.labels.set_label`), so it stops counting if a rerun gives the id
to another vehicle. Export writes the labels that still belong to their track, with the stored path.

Example::

    export_labels(Path("traffic.duckdb"), Path("labels.csv"))
    import_labels(Path("other.duckdb"), Path("labels.csv"), labelled_by="ana")
"""

from __future__ import annotations

import csv
import io
from collections import defaultdict
from pathlib import Path, PurePath

from app import TRACK_LABELS
from app.audit.manual_counts import csv_delimiter
from app.errors import InputFormatError
from app.report.source import open_database
from app.store import labels as label_store
from app.store.database import Database, require_database_file
from app.store.times import utc_now

LABEL_COLUMNS: tuple[str, ...] = ("video", "track_id", "class")

AUTHOR_COLUMN = "labelled_by"
"""The optional column of who made a label."""


def _fail(path: Path, row: int, column: str, message: str) -> InputFormatError:
    return InputFormatError(f"{path} row {row}, column {column}: {message}")


def read_labels(path: Path) -> list[tuple[int, str, int, str, str | None]]:
    """The rows of a labels CSV: ``(row number, video, track_id, class, labelled_by or None)``, header checked,
    values not yet matched to the database. Raises :class:`InputFormatError` naming the row and column of the first
    bad cell, or for a file without a row under its header."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            text = handle.read()
        rows = list(csv.reader(io.StringIO(text), delimiter=csv_delimiter(text.partition("\n")[0])))
    except UnicodeDecodeError:
        raise InputFormatError(f"{path}: not a UTF-8 text file") from None
    if not rows:
        raise InputFormatError(f"{path}: empty file (expected the header {','.join(LABEL_COLUMNS)})")
    header = [cell.strip().lower() for cell in rows[0]]
    for name in LABEL_COLUMNS:
        if header.count(name) != 1:
            problem = "missing from" if name not in header else "repeated in"
            raise _fail(
                path, 1, name, f"{problem} the header {','.join(rows[0])!r} (expected {','.join(LABEL_COLUMNS)})"
            )
    where = {name: header.index(name) for name in LABEL_COLUMNS}
    author = header.index(AUTHOR_COLUMN) if AUTHOR_COLUMN in header else None
    labels = []
    for number, cells in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in cells):
            continue
        past = [i for i in range(len(header), len(cells)) if cells[i].strip()]
        if past:
            message = f"{cells[past[0]].strip()!r} lies past the header's {len(header)} columns"
            raise _fail(path, number, str(past[0] + 1), message)
        values = {name: cells[i].strip() if i < len(cells) else "" for name, i in where.items()}
        for name, value in values.items():
            if not value:
                raise _fail(path, number, name, "empty")
        if not values["track_id"].isdigit():
            raise _fail(path, number, "track_id", f"{values['track_id']!r} is not a track id (a whole number)")
        label = values["class"].lower()
        if label not in TRACK_LABELS:
            raise _fail(
                path,
                number,
                "class",
                f"unknown class {values['class']!r} (expected {', '.join(TRACK_LABELS)})",
            )
        by = cells[author].strip() if author is not None and author < len(cells) else ""
        labels.append((number, values["video"], int(values["track_id"]), label, by or None))
    if not labels:
        raise InputFormatError(f"{path}: no rows under the header")
    return labels


def import_labels(db_path: Path, csv_path: Path, labelled_by: str) -> int:
    """Store the labels of ``csv_path`` in one transaction (each replaces the track's label); returns how many.

    A video no processed video matches (by stored path, else by file name), a file name two processed videos
    share, a track the video does not have, or a track labelled twice in the file is an :class:`InputFormatError`
    naming the row and column, and nothing is stored.
    """
    csv_path = Path(csv_path)
    labels = read_labels(csv_path)
    db = Database(Path(db_path))
    require_database_file(db.path, "process the videos first")
    db.ensure_schema()
    when = utc_now()
    with db.transaction() as connection:
        by_path: dict[str, int] = {}
        by_name: dict[str, list[int]] = defaultdict(list)
        for stored in label_store.video_rows(connection):
            by_path[stored["path"]] = stored["video_id"]
            by_name[PurePath(stored["path"]).name].append(stored["video_id"])
        seen: dict[tuple[int, int], int] = {}
        for number, video, track_id, label, by in labels:
            video_id = by_path.get(video)
            if video_id is None:
                named = by_name.get(PurePath(video).name, [])
                if len(named) > 1:
                    raise _fail(
                        csv_path,
                        number,
                        "video",
                        f"{len(named)} processed videos are named {PurePath(video).name!r}: give the stored "
                        "path (as `labels export` writes it)",
                    )
                if not named:
                    raise _fail(csv_path, number, "video", f"no processed video has the path or name {video!r}")
                video_id = named[0]
            if (video_id, track_id) in seen:
                raise _fail(
                    csv_path,
                    number,
                    "track_id",
                    f"track {track_id} of {video!r} is labelled in row {seen[(video_id, track_id)]} already",
                )
            seen[(video_id, track_id)] = number
            if not label_store.set_label(connection, video_id, track_id, label, by or labelled_by, when):
                raise _fail(csv_path, number, "track_id", f"video {video!r} has no track {track_id}")
    return len(labels)


def export_labels(db_path: Path, csv_path: Path) -> int:
    """Write every label that still belongs to its stored track to ``csv_path`` (header
    ``video,track_id,class,labelled_by``, the video as its stored path), sorted by video and track; returns how
    many."""
    db = open_database(db_path)
    with db.transaction() as connection:
        paths = {v["video_id"]: v["path"] for v in label_store.video_rows(connection)}
        rows = sorted(
            (paths[r["video_id"]], int(r["track_id"]), r["label"], r["labelled_by"])
            for r in label_store.labelled_tracks(connection, TRACK_LABELS)
        )
    csv_path = Path(csv_path)
    with csv_path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow((*LABEL_COLUMNS, AUTHOR_COLUMN))
        writer.writerows(rows)
    return len(rows)
