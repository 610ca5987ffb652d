"""Accuracy report: the tool's counts against a person's manual counts, window by window, and the class confusion
of the crossings a person reviewed (``traffic-job report accuracy``).

Windows (one row per manual count: camera, line and direction or turning movement, class and interval)::

    camera_id, line_id, direction, from_zone, to_zone, class, interval_start, interval_end, manual, counted, error,
    error_pct, ratio, ratio_low, ratio_high, reviewed, video_min, source

A line count has ``line_id`` and ``direction`` (``from_zone`` and ``to_zone`` empty), a turning-movement count
``from_zone`` and ``to_zone`` (``line_id`` and ``direction`` empty); lines come first within a camera. The CSV
has the two movement columns only when a window counts a movement (:func:`without_empty_places`). ``counted``
is the tool's count over the same interval, line, direction and class, from the ``counted_crossings`` view
(reviews applied; ``all`` sums over directions or classes), or over the same interval, movement and class from the
``movements`` table (:func:`app.store.audits.counted_movements`: movements starting in the interval, reviews
applied through their track); ``error = counted - manual`` in vehicles, ``error_pct = 100 * error / manual``;
``ratio = counted / manual`` with ``[ratio_low, ratio_high]`` its exact 95 % Poisson interval
(:func:`ratio_interval`); ``reviewed`` how many of the counted crossings (or movements) a person has reviewed;
``video_min`` the minutes of processed video in the interval (0: nothing was recorded, so ``counted`` and the
figures after it are empty); ``source`` where the manual count came from (file name or ``tally``).

Totals (one row per camera, line and direction or movement, and class, over its windows that hold some processed
video; ``params["unrecorded_windows"]`` says how many hold none, ``params["partial_windows"]`` how many only
part of their interval) have the same figures after ``windows``, ``first_start`` and ``last_end``. Confusion (one
row per camera, class the tool counted and what the person saw: a class, ``not a vehicle`` or ``counted twice``):
``crossings`` and ``share`` of the reviewed crossings of that counted class. A reviewed track whose class came from
a classifier that learnt from its label (``classify apply``) is left out of it, counted per camera in
``params["learnt_reviews"]``: its class repeats what the person said.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from scipy.special import gammaincinv
from sqlalchemy.engine import Connection

from app.report.flows import Span, video_spans
from app.report.source import read_report, report_period
from app.report.table import ReportTable, class_order, shown_minutes
from app.store import audits, report_queries
from app.store.database import Database

CONFIDENCE = 0.95

_FIGURES = ("manual", "counted", "error", "error_pct", "ratio", "ratio_low", "ratio_high", "reviewed", "video_min")
_WHAT = ("camera_id", "line_id", "direction", "from_zone", "to_zone", "class")
"""What a window counted: a line and direction, or a movement (the other two None), and a class."""
WINDOW_COLUMNS: tuple[str, ...] = (
    *_WHAT,
    "interval_start",
    "interval_end",
    *_FIGURES,
    "source",
)
TOTAL_COLUMNS: tuple[str, ...] = (
    *_WHAT,
    "windows",
    "first_start",
    "last_end",
    *_FIGURES,
)
CONFUSION_COLUMNS: tuple[str, ...] = ("camera_id", "counted_class", "reviewed_as", "crossings", "share")

NOT_A_VEHICLE = "not a vehicle"
COUNTED_TWICE = "counted twice"


def without_empty_places(table: ReportTable, lines: bool = True) -> ReportTable:
    """``table`` (windows or totals) without the movement columns where no row counts a movement, and (``lines``)
    without the line columns where no row counts a line: what a page shows of one camera's audits; the CSV keeps
    the line columns, so that a file of line audits has the columns it had before movements were audited."""
    places = (("line_id", "direction"), ("from_zone", "to_zone")) if lines else (("from_zone", "to_zone"),)
    empty = [
        name for pair in places for name in pair if all(row[table.columns.index(pair[0])] is None for row in table.rows)
    ]
    keep = [i for i, name in enumerate(table.columns) if name not in empty]
    return ReportTable(
        table.kind, tuple(table.columns[i] for i in keep), tuple(tuple(r[i] for i in keep) for r in table.rows),
        table.params,
    )  # fmt: skip


def ratio_interval(counted: int, manual: int, level: float = CONFIDENCE) -> tuple[float | None, float | None]:
    """Exact (Garwood) Poisson interval of the ratio counted / manual, the manual count taken as the truth.

    ``counted`` is read as a Poisson count with mean ``ratio * manual``; the bounds are the gamma quantiles
    ``G(k, a/2) / manual`` and ``G(k + 1, 1 - a/2) / manual`` (``k = counted``, ``a = 1 - level``; the lower
    bound is 0 when nothing was counted). It is exact for small counts and never narrower than a binomial
    interval of misses would be, so a handful of vehicles gives a wide interval. (None, None) when
    ``manual`` is 0.
    """
    if manual <= 0:
        return None, None
    alpha = 1.0 - level
    low = 0.0 if counted == 0 else float(gammaincinv(counted, alpha / 2))
    high = float(gammaincinv(counted + 1, 1.0 - alpha / 2))
    return round(low / manual, 3), round(high / manual, 3)


def _figures(manual: int, counted: int, reviewed: int, video_min: float) -> tuple[Any, ...]:
    """The values of the :data:`_FIGURES` columns; without any video (``video_min`` 0) the tool counted nothing
    there, so the comparison's cells are empty rather than a miss of every vehicle."""
    if video_min <= 0:
        return (manual, None, None, None, None, None, None, reviewed, 0.0)
    error = counted - manual
    error_pct = round(100.0 * error / manual, 1) if manual else None
    ratio = round(counted / manual, 3) if manual else None
    return (
        manual,
        counted,
        error,
        error_pct,
        ratio,
        *ratio_interval(counted, manual),
        reviewed,
        shown_minutes(video_min),
    )


def partly_recorded(video_min: float, start: datetime, end: datetime) -> bool:
    """Whether a window ``[start, end)`` holds some processed video but not all of it (to 0.01 min)."""
    return 0 < video_min < (end - start).total_seconds() / 60 - 0.01


def _video_minutes(spans: Sequence[Span], start: datetime, end: datetime) -> float:
    """Minutes of [start, end) that the spans of a camera's videos cover."""
    seconds = sum(max(0.0, (min(end, s1) - max(start, s0)).total_seconds()) for s0, s1 in spans)
    return min(seconds, (end - start).total_seconds()) / 60.0


def _reviewed_as(row: Mapping[str, Any]) -> str:
    if row["decision"] == "not_vehicle":
        return NOT_A_VEHICLE
    if row["decision"] == "duplicate":
        return COUNTED_TWICE
    return row["seen_class"] or row["counted_class"]


@dataclass(frozen=True)
class AccuracyReport:
    """The three tables of the accuracy report (see the module docstring), each a ``ReportTable`` of kind
    ``accuracy``."""

    windows: ReportTable
    totals: ReportTable
    confusion: ReportTable

    def to_json(self) -> dict[str, Any]:
        return {"params": self.windows.params, "windows": self.windows.records(), "totals": self.totals.records(),
                "confusion": self.confusion.records()}  # fmt: skip


def _what(w: Mapping[str, Any]) -> tuple[Any, ...]:
    """The :data:`_WHAT` values of a line window or a movement window (query rows of either kind)."""
    return (w["camera_id"], w.get("line_id"), w.get("direction"), w.get("from_zone"), w.get("to_zone"), w["class"])


def _what_order(what: tuple[Any, ...]) -> tuple[Any, ...]:
    """Sort key of :data:`_WHAT` values: by camera, lines before movements, then by line or movement, direction
    and class."""
    camera, line, direction, origin, destination, cls = what
    return (camera, line is None, line or "", origin or "", destination or "", direction or "", class_order(cls), cls)


def _window_order(w: Mapping[str, Any]) -> tuple[Any, ...]:
    """Sort key of windows: by camera, lines before movements, line or movement, interval, direction and class."""
    where, rest = _what_order(_what(w))[:5], _what_order(_what(w))[5:]
    return (*where, w["start_ts"], w["end_ts"], *rest)


def _uncounted_classes(groups: Mapping[tuple[Any, ...], Sequence[tuple[Mapping[str, Any], float]]]) -> dict[str, dict]:
    """Per camera, the classes its manual counts hold vehicles of while the tool counted none of them in the same
    recorded windows: ``{camera: {class: manual vehicles}}`` (a detector without a van class, say)."""
    manual: dict[tuple[str, str], int] = defaultdict(int)
    counted: dict[tuple[str, str], int] = defaultdict(int)
    for what, members in groups.items():
        camera, cls = what[0], what[-1]
        for w, video_min in members:
            if cls != audits.ALL and video_min > 0:
                manual[(camera, cls)] += int(w["manual"])
                counted[(camera, cls)] += int(w["counted"])
    uncounted: dict[str, dict] = defaultdict(dict)
    for (camera, cls), n in sorted(manual.items()):
        if n > 0 and counted[(camera, cls)] == 0:
            uncounted[camera][cls] = n
    return dict(uncounted)


def _lost_places(
    windows: Sequence[Mapping[str, Any]],
    movement_windows: Sequence[Mapping[str, Any]],
    places: Mapping[str, Mapping[Any, set[str]]],
) -> dict[str, list[str]]:
    """The audited lines, directions and zones that the cameras' stored zones no longer have."""
    lines: set[str] = set()
    directions: set[str] = set()
    zone_ids: set[str] = set()
    for w in windows:
        camera = places.get(w["camera_id"])
        if camera is None:
            continue
        if w["line_id"] not in camera:
            lines.add(f"{w['camera_id']}:{w['line_id']}")
        elif w["direction"] != audits.ALL and w["direction"] not in camera[w["line_id"]]:
            directions.add(f"{w['camera_id']}:{w['line_id']}:{w['direction']}")
    for w in movement_windows:
        if w["camera_id"] not in places:
            continue
        polygons = places[w["camera_id"]][None]
        zone_ids.update(f"{w['camera_id']}:{zone}" for zone in (w["from_zone"], w["to_zone"]) if zone not in polygons)
    return {"lost_lines": sorted(lines), "lost_directions": sorted(directions), "lost_zones": sorted(zone_ids)}


def accuracy_tables(
    windows: Sequence[Mapping[str, Any]],
    confusion: Sequence[Mapping[str, Any]],
    spans: Mapping[str, Sequence[Span]],
    params: dict[str, Any] | None = None,
    movement_windows: Sequence[Mapping[str, Any]] = (),
    places: Mapping[str, Mapping[Any, set[str]]] | None = None,
) -> AccuracyReport:
    """The report from query rows (pure: no database).

    windows: :func:`app.store.audits.audited_windows` rows. confusion: :func:`app.store.audits.review_confusion`
    rows. spans: :func:`app.report.flows.video_spans`. movement_windows:
    :func:`app.store.audits.audited_movement_windows` rows. places: what each camera can count as last processed
    (:func:`app.store.report_queries.camera_places`). Audited places a camera with stored zones no longer has
    (renamed or removed: nothing is counted there) are listed in ``params``: ``lost_lines`` (``camera:line``),
    ``lost_directions`` (``camera:line:direction`` of a line still there) and ``lost_zones`` (``camera:zone``, an
    origin or destination of an audited movement).
    """
    params = dict(params or {}, confidence=CONFIDENCE)
    params.update(_lost_places(windows, movement_windows, places or {}))
    rows = []
    groups: dict[tuple[Any, ...], list[tuple[Mapping[str, Any], float]]] = defaultdict(list)
    for w in sorted((*windows, *movement_windows), key=_window_order):
        video_min = _video_minutes(spans.get(w["camera_id"], ()), w["start_ts"], w["end_ts"])
        figures = _figures(int(w["manual"]), int(w["counted"]), int(w["reviewed"]), video_min)
        rows.append((*_what(w), w["start_ts"], w["end_ts"], *figures, w["source"]))
        groups[_what(w)].append((w, video_min))
    totals = []
    params["uncounted_classes"] = _uncounted_classes(groups)
    params["overlapping_windows"] = _overlapping_windows(groups)
    params["unrecorded_windows"] = sum(v == 0 for members in groups.values() for _, v in members)
    params["partial_windows"] = sum(
        partly_recorded(v, w["start_ts"], w["end_ts"]) for members in groups.values() for w, v in members
    )
    for key in sorted(groups, key=_what_order):
        members = [(w, v) for w, v in groups[key] if v > 0]  # a window without video says nothing of the count
        if not members:
            continue
        n_manual, n_counted, n_reviewed = (
            sum(int(w[name]) for w, _ in members) for name in ("manual", "counted", "reviewed")
        )
        totals.append(
            (
                *key,
                len(members),
                min(w["start_ts"] for w, _ in members),
                max(w["end_ts"] for w, _ in members),
                *_figures(n_manual, n_counted, n_reviewed, sum(v for _, v in members)),
            )
        )
    seen: dict[tuple[str, str, str], int] = defaultdict(int)
    learnt: dict[str, int] = defaultdict(int)
    for row in confusion:
        if row.get("learnt"):  # its class came from a classifier taught by this very review: no test of it
            learnt[row["camera_id"]] += int(row["crossings"])
        else:
            seen[(row["camera_id"], row["counted_class"], _reviewed_as(row))] += int(row["crossings"])
    params["learnt_reviews"] = dict(sorted(learnt.items()))
    per_class: dict[tuple[str, str], int] = defaultdict(int)
    for (camera, counted, _), n in seen.items():
        per_class[(camera, counted)] += n
    confusion_rows = [
        (camera, counted, reviewed_as, n, round(n / per_class[(camera, counted)], 3))
        for (camera, counted, reviewed_as), n in sorted(
            seen.items(), key=lambda item: (item[0][0], class_order(item[0][1]), item[0][1], class_order(item[0][2]),
                                            item[0][2]))
    ]  # fmt: skip
    return AccuracyReport(
        ReportTable("accuracy", WINDOW_COLUMNS, tuple(rows), params),
        ReportTable("accuracy", TOTAL_COLUMNS, tuple(totals), params),
        ReportTable("accuracy", CONFUSION_COLUMNS, tuple(confusion_rows), params),
    )


def _overlapping_windows(groups: Mapping[tuple[Any, ...], list[tuple[Mapping[str, Any], float]]]) -> dict[str, int]:
    """``{camera: n}``: windows that overlap an earlier one of the same line or movement, direction and class (a
    tally inside an imported quarter-hour, an hourly count beside its quarters), whose vehicles the totals add
    twice, in the manual and in the counted column alike."""
    overlapping: dict[str, int] = defaultdict(int)
    for key, members in groups.items():
        latest_end = None
        recorded = [member for member in members if member[1] > 0]  # as the totals: the others are not added
        for w, _ in sorted(recorded, key=lambda member: (member[0]["start_ts"], member[0]["end_ts"])):
            if latest_end is not None and w["start_ts"] < latest_end:
                overlapping[key[0]] += 1
            latest_end = w["end_ts"] if latest_end is None else max(latest_end, w["end_ts"])
    return dict(sorted(overlapping.items()))


def accuracy_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
) -> AccuracyReport:
    """Manual counts against the tool's counts, and the confusion of reviewed crossings (module docstring).

    camera: one camera id, or None for all. start, end: ISO 8601 strings or datetimes (naive UTC; a bare date for
    ``end`` includes that day): windows that start in [start, end), reviewed crossings in it. Raises
    :class:`app.errors.ConfigError` for a bad value, :class:`app.errors.DatabaseError` for a missing or outdated
    database.
    """
    t0, t1 = report_period(start, end)

    def query(connection: Connection) -> tuple[list, list, list, list, dict[str, dict[str, set[str]]]]:
        return (
            audits.audited_windows(connection, camera, t0, t1),
            audits.review_confusion(connection, camera, t0, t1),
            report_queries.camera_videos(connection, camera),
            audits.audited_movement_windows(connection, camera, t0, t1),
            report_queries.camera_places(connection),
        )

    (windows, confusion, videos, movements, places), params = read_report(db_path, camera, t0, t1, query)
    return accuracy_tables(windows, confusion, video_spans(videos), params, movements, places)


def lost_notes(params: Mapping[str, Any], camera: str | None = None) -> list[str]:
    """Notes on the audited lines, directions and zones a camera file no longer has (of ``camera``, or all)."""
    notes = []
    for key, what in (("lost_lines", "line(s)"), ("lost_directions", "direction(s)"), ("lost_zones", "zone(s)")):
        lost = [
            place if camera is None else place.partition(":")[2]
            for place in params.get(key, [])
            if camera is None or place.partition(":")[0] == camera
        ]
        if lost:
            notes.append(
                f"manual counts of {len(lost)} {what} the camera file no longer has ({', '.join(lost[:5])}): renamed "
                "or removed, so the tool counts nothing there"
            )
    return notes


def uncounted_notes(params: Mapping[str, Any], camera: str | None = None) -> list[str]:
    """Notes on the classes the manual counts hold that the tool never counted (of ``camera``, or all)."""
    notes = []
    for cam, classes in params.get("uncounted_classes", {}).items():
        if camera is not None and cam != camera:
            continue
        listed = ", ".join(f"{n} {cls}" for cls, n in classes.items())
        hint = (
            ": COCO weights have no van class; `--van-from truck`, or a classifier trained on a few reviewed vans, "
            "gives one (docs/classifier.md)"
            if "van" in classes
            else ": the detector may not know the class, or the camera file's classes filter leave it out"
        )
        notes.append(f"camera {cam}: the manual counts hold {listed}, and the tool counted none of them{hint}")
    return notes


def overlap_notes(params: Mapping[str, Any], camera: str | None = None) -> list[str]:
    """Notes on audited windows that overlap another of the same place and class (of ``camera``, or all)."""
    return [
        f"camera {cam}: {n} audited window(s) overlap another of the same line or movement, direction and class, so "
        "the totals add the vehicles of the overlap twice, manual and counted alike (`traffic-job audit list` shows "
        "the windows, `audit delete` removes one)"
        for cam, n in params.get("overlapping_windows", {}).items()
        if camera is None or cam == camera
    ]


def partial_note(partial: int, windows: int) -> str:
    """Why ``partial`` of ``windows`` audited windows count fewer vehicles than were there (every format says it)."""
    return (
        f"{partial} of {windows} windows are only partly covered by processed video (see video_min): the tool cannot "
        "count what was not recorded, so their counted falls short of the manual count by what the rest held"
    )


def learnt_note(learnt: int) -> str:
    """Why ``learnt`` reviewed crossings are not in the confusion (every format says it)."""
    return (
        f"{learnt} reviewed crossing{'s are' if learnt != 1 else ' is'} left out of the class confusion: the "
        "classifier applied (`classify apply`) learnt from their labels, so their class would score it on its own "
        "training labels (review other crossings, or see `classify eval`)"
    )


def format_accuracy(report: AccuracyReport) -> str:
    """The totals and the confusion as text, for the terminal."""
    rows = []
    for r in report.totals.records():
        pct = "-" if r["error_pct"] is None else f"{r['error_pct']:+.1f}"
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.3f} ({r['ratio_low']:.3f}-{r['ratio_high']:.3f})"
        where = r["line_id"] if r["line_id"] is not None else f"{r['from_zone']}->{r['to_zone']}"
        rows.append((r["camera_id"], where, r["direction"] or "-", r["class"], r["windows"], r["manual"],
                     r["counted"], f"{r['error']:+d}", pct, ratio))  # fmt: skip
    header = ("camera", "line or movement", "direction", "class", "windows", "manual", "counted", "error", "error%")
    widths = [max([len(header[i])] + [len(str(row[i])) for row in rows]) for i in range(len(header))]
    lines = []
    for row in [(*header, "ratio (95% interval)"), *rows]:
        left = " ".join(f"{row[i]!s:<{widths[i]}}" for i in range(4))
        right = " ".join(f"{row[i]!s:>{widths[i]}}" for i in range(4, len(header)))
        lines.append(f"{left} {right}  {row[-1]}")
    if not report.windows.rows:
        lines.append("no manual counts in this period (import some with `traffic-job audit import`)")
    for note in lost_notes(report.totals.params):
        lines.append(f"note: {note}")
    unrecorded = report.totals.params.get("unrecorded_windows", 0)
    if unrecorded:
        lines.append(
            f"note: {unrecorded} of {len(report.windows)} windows hold no processed video and are left out of the "
            "totals (they are in the windows table, with video_min 0)"
        )
    partial = report.totals.params.get("partial_windows", 0)
    if partial:
        lines.append(f"note: {partial_note(partial, len(report.windows))}")
    lines += [f"note: {note}" for note in uncounted_notes(report.totals.params)]
    lines += [f"note: {note}" for note in overlap_notes(report.totals.params)]
    learnt = sum(report.totals.params.get("learnt_reviews", {}).values())
    if learnt:
        lines.append(f"note: {learnt_note(learnt)}")
    if report.confusion.rows:
        lines.append("reviewed crossings: counted as -> reviewed as")
        lines += [f"  {r['camera_id']}: {r['counted_class']} -> {r['reviewed_as']}: {r['crossings']} "
                  f"({100 * r['share']:.0f}%)" for r in report.confusion.records()]  # fmt: skip
    else:
        lines.append("no reviewed crossings in this period (review them in `traffic-job ui`)")
    return "\n".join(lines)
