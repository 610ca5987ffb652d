"""HTML reports: one self-contained file (inline CSS, plots as base64 PNG, no external link) per report kind.

Each kind has its own report, with a section per camera:

- ``summary``: totals per approach, peak hour and PHF (with why a cell is empty), and the trajectories over a
  frame of the camera (the first frame of its first stored video that still exists on disk, else a blank canvas
  of the camera's size) with its zones;
- ``flows``: flows over time per line and direction with the video coverage of each interval, and the table;
- ``movements``: the O-D heat map and matrix;
- ``dwell``: dwell histograms and statistics;
- ``speeds``: speed histograms per line and direction with the 85th percentile marked, and the statistics;
- ``accuracy``: the manual counts against the tool's, totals and windows, and the confusion of reviewed crossings.

The flows report also shows, beside each camera's flows, the accuracy audited for that camera (or says that none
was).

Every text that comes from the database or the command line is HTML-escaped.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app import __version__
from app.camera_file import zones_from_rows
from app.report.accuracy import (
    AccuracyReport,
    accuracy_report,
    learnt_note,
    lost_notes,
    overlap_notes,
    partial_note,
    partly_recorded,
    uncounted_notes,
    without_empty_places,
)
from app.report.dwell import dwell_report
from app.report.flows import flows_report, overlapping_videos, video_span
from app.report.frames import camera_backdrop
from app.report.movements import movements_report
from app.report.plots import dwell_figure, figure_png, flows_figure, od_figure, speeds_figure
from app.report.source import open_database, report_period
from app.report.speeds import speed_warning_lines, speeds_report
from app.report.summary import summary_table
from app.report.table import REPORT_KINDS, ReportTable
from app.report.timerange import parse_interval
from app.report.trajectories import trajectories_image
from app.store import report_queries, reviews
from app.store.database import Database
from app.store.times import utc_now

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px;
       color: #222; padding: 0 1em; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 2px solid #888; padding-bottom: 0.2em; margin-top: 2em; }
.meta { color: #555; font-size: 0.9em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; }
th { background: #f0f0f0; position: sticky; top: 0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr:nth-child(even) td { background: #fafafa; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
details { margin: 0.5em 0 1em; } summary { cursor: pointer; color: #225; }
.empty { color: #777; font-style: italic; }
"""


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, datetime):  # to the minute where that is exact, else to the second or millisecond
        if value.microsecond:
            return value.isoformat(sep=" ", timespec="milliseconds")
        return value.strftime("%Y-%m-%d %H:%M" if value.second == 0 else "%Y-%m-%d %H:%M:%S")
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def html_table(table: ReportTable) -> str:
    """``table`` as an HTML table (numbers right-aligned), or a note when it has no rows."""
    if not table.rows:
        return '<p class="empty">no rows</p>'
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = []
    for row in table.rows:
        cells = "".join(
            f'<td class="num">{html.escape(_text(v))}</td>'
            if isinstance(v, (int, float)) and not isinstance(v, bool)
            else f"<td>{html.escape(_text(v))}</td>"
            for v in row
        )
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _bgr_png(image: np.ndarray) -> bytes:
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError("could not encode the image as PNG")
    return encoded.tobytes()


def _of_camera(table: ReportTable, camera: str) -> ReportTable:
    i = table.columns.index("camera_id")
    rows = tuple(row for row in table.rows if row[i] == camera)
    return ReportTable(table.kind, table.columns, rows, table.params)


def _anchor(camera: str) -> str:
    return "camera-" + re.sub(r"[^A-Za-z0-9_-]", "_", camera)


WIDENED = ("flows", "summary")
"""Reports whose period is widened to whole intervals (the flows' buckets); the others count the period asked."""


def widened(params: dict[str, Any], start: datetime | None, end: datetime | None, minutes: int) -> str:
    """`` (06:00 to 06:00:15 asked, widened to whole 15-min intervals)`` where the flows' period is not the one
    asked (``start``, ``end``); "" where it is."""
    asked = {"start": start, "end": end}
    if all(asked[key] is None or asked[key] == params.get(key) for key in asked):
        return ""
    return f" ({_period(asked)} asked, widened to whole {minutes}-min intervals)"


def _period(params: dict[str, Any]) -> str:
    start, end = params.get("start"), params.get("end")
    if start is None and end is None:
        return "all stored recordings"
    return f"{_text(start) or 'first recording'} to {_text(end) or 'last recording'}"


def _trajectories_section(
    db: Database,
    camera: str,
    videos: Sequence[dict[str, Any]],
    start: datetime | None,
    end: datetime | None,
    max_tracks: int,
) -> str:
    with db.transaction() as connection:
        camera_row, zone_rows = report_queries.camera_zones(connection, camera)
        points = report_queries.trajectories(connection, camera, start, end, max_tracks)

    def overlaps(video: dict[str, Any]) -> bool:
        span = video_span(video)
        return span is not None and (start is None or span[1] >= start) and (end is None or span[0] < end)

    in_period = [v for v in videos if overlaps(v)] or list(videos)
    size = None
    if camera_row and camera_row["width"] and camera_row["height"]:
        size = (camera_row["width"], camera_row["height"])
    elif in_period and in_period[0]["width"]:
        size = (in_period[0]["width"], in_period[0]["height"])
    backdrop, source = camera_backdrop([v["path"] for v in in_period], size)
    height, width = backdrop.shape[:2]
    zones = zones_from_rows(camera, size or (width, height), zone_rows)
    if zones is not None:
        zones = zones.rescaled(width, height)
    sizes = {v["video_id"]: (v["width"], v["height"]) for v in videos}
    image = trajectories_image(backdrop, points, sizes, zones)
    n_tracks = len({(p["video_id"], p["track_id"]) for p in points})
    where = f"first frame of {source}" if source != "blank" else "blank canvas (no stored video file found)"
    pruned = sum(v["points_pruned_at"] is not None for v in in_period)
    gone = f" {pruned} of its {len(in_period)} videos have no track points left to draw (`db prune`)." if pruned else ""
    return (
        _img(_bgr_png(image), f"trajectories of camera {camera}")
        + f'<p class="meta">{n_tracks} tracks (a fixed sample of at most {max_tracks}) over the '
        f"{html.escape(where)}.{gone}</p>"
    )


def _audited(accuracy: AccuracyReport | None) -> AccuracyReport:
    """The accuracy report of a ``flows`` or ``accuracy`` page (the kinds that read one)."""
    if accuracy is None:
        raise ValueError("this report kind reads no accuracy report")
    return accuracy


def _accuracy_section(report: AccuracyReport, camera: str, detailed: bool, still_counted: int = 0) -> str:
    """A camera's audited accuracy: totals per line and direction or movement, and class (and with ``detailed``
    each window and the confusion of reviewed crossings), or a note that it has none. ``still_counted``: how many of
    its reviewed crossings still count (the rest were counted twice, or their vehicle judged no vehicle)."""
    totals = _of_camera(report.totals, camera)
    windows = _of_camera(report.windows, camera)
    if not windows.rows:
        audits = (
            '<p class="empty">No manual counts audited for this camera in this period (import them with '
            "<code>traffic-job audit import</code>, or tally them in <code>traffic-job ui</code>).</p>"
        )
    else:
        audits = html_table(without_empty_places(totals)) if totals.rows else ""
        params = report.totals.params
        for note in [*lost_notes(params, camera), *uncounted_notes(params, camera), *overlap_notes(params, camera)]:
            audits += f'<p class="meta">{html.escape(note[0].upper() + note[1:])}.</p>'
        unrecorded = sum(w["video_min"] == 0 for w in windows.records())
        if unrecorded:
            audits += (
                f'<p class="meta">{unrecorded} audited windows of this camera hold no processed video and are left '
                "out of these totals.</p>"
            )
        partial = sum(
            partly_recorded(w["video_min"], w["interval_start"], w["interval_end"]) for w in windows.records()
        )
        if partial:
            audits += f'<p class="meta">{html.escape(partial_note(partial, len(windows)))}.</p>'
        if detailed:
            per_window = without_empty_places(windows)
            audits += (
                f"<details><summary>Audited windows ({len(per_window)})</summary>{html_table(per_window)}</details>"
            )
    confusion = _of_camera(report.confusion, camera)
    if detailed:
        audits += "<h3>Reviewed crossings</h3>" + (
            html_table(confusion) if confusion.rows else '<p class="empty">No reviewed crossings in this period.</p>'
        )
    elif confusion.rows:
        seen = sum(confusion.column("crossings"))
        gone = seen - still_counted
        out = f", {gone} of them no longer counted (counted twice, or of a vehicle judged none)" if gone else ""
        audits += f'<p class="meta">{seen} crossing{"" if seen == 1 else "s"} reviewed by a person{out}.</p>'
    learnt = report.totals.params.get("learnt_reviews", {}).get(camera, 0)
    if learnt:
        audits += f'<p class="meta">{html.escape(learnt_note(learnt))}.</p>'
    return audits


TITLES = {
    "summary": "Traffic summary",
    "flows": "Traffic flows",
    "movements": "Turning movements",
    "dwell": "Dwell times",
    "speeds": "Speeds",
    "accuracy": "Audited accuracy",
}


def _notes(kind: str, minutes: int, per: str) -> str:
    text = {
        "summary": "Totals per approach over the period; peak hour = busiest 60 minutes on interval boundaries; "
        "PHF = peak-hour volume / (4 &times; highest 15-min volume in it); <em>note</em> says why a "
        "peak-hour cell is empty.",
        "flows": (
            f"Vehicles per hour of recorded video in each {minutes}-min interval (count &times; 60 / video minutes)"
            if per == "hour"
            else f"Vehicles counted per {minutes}-min interval"
        )
        + "; grey steps: share of the interval with video; hatched: no video (not: no traffic).",
        "movements": "Vehicles per origin and destination zone.",
        "dwell": "Completed visits of dwell zones; visits still going on at the end of a video are counted apart.",
        "speeds": "Speed of each vehicle at the count line (km/h, calibrated cameras only); red line: the 85th "
        "percentile (v85), dashed: the median.",
        "accuracy": "Manual counts against the tool's counts over the same windows (reviews applied); error = "
        "counted &minus; manual; ratio = counted / manual with its exact 95 % Poisson interval; "
        "video_min: minutes of processed video in the window.",
    }[kind]
    return f'<p class="meta">{text}</p>'


def _overlap_note(videos: Sequence[dict[str, Any]], start: datetime | None, end: datetime | None) -> str:
    """A warning naming the camera's videos whose recordings share time inside the period (their vehicles are
    counted twice there), or "" when none do."""
    shared = []
    for a, b, (lo, hi) in overlapping_videos(videos):
        if (start is None or hi > start) and (end is None or lo < end):
            minutes = (hi - lo).total_seconds() / 60
            shared.append(
                f"{Path(a['path']).name} and {Path(b['path']).name} ({minutes:.1f} min from {lo:%Y-%m-%d %H:%M})"
            )
    if not shared:
        return ""
    return (
        '<p class="meta"><strong>Videos that overlap in time:</strong> '
        + html.escape("; ".join(shared))
        + ". Both of each pair are counted, so the flows of that time count its vehicles twice.</p>"
    )


def _reviewed_note(seen: int, counted: int) -> str:
    """How many of a camera's counted crossings of the period a person has reviewed (``traffic-job ui``)."""
    return (
        (
            f'<p class="meta reviewed">Reviewed by a person: {seen} of the {counted} counted crossings '
            f"({100 * seen / counted:.0f} %); crossings a person marked as not a vehicle or counted twice are "
            "left out of the counts, re-classed ones count in the class the person saw.</p>"
        )
        if counted
        else ""
    )


def write_html(
    db_path: str | Path | Database,
    out_path: str | Path,
    kind: str = "summary",
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
    interval_min: int | str = 15,
    title: str | None = None,
    max_tracks: int = 300,
    per: str = "hour",
    only_recorded: bool = False,
) -> Path:
    """Write the ``kind`` HTML report (see the module docstring) of ``camera`` (or every camera); returns
    ``out_path``.

    Other arguments as for :func:`app.report.flows.flows_report`; ``per`` as for
    :func:`app.report.plots.plot_flows`; ``max_tracks`` bounds the trajectories drawn per camera. The file needs
    nothing else to display: CSS inline, images as ``data:`` URIs.
    """
    if kind not in REPORT_KINDS:
        raise ValueError(f"unknown report kind {kind!r} (expected one of {', '.join(REPORT_KINDS)})")
    minutes = parse_interval(interval_min)
    db = open_database(db_path)
    t0, t1 = report_period(start, end)
    with db.transaction() as connection:
        report_queries.check_camera(connection, camera)
        videos = report_queries.camera_videos(connection, camera)
        dwell_times = report_queries.dwell_times(connection, camera, t0, t1) if kind == "dwell" else []
        speeds = report_queries.crossing_speeds(connection, camera, t0, t1) if kind == "speeds" else []
    flows = flows_report(db, camera, start, end, minutes, only_recorded=only_recorded)
    # beside the flows, the reviews and audits of the period the flows show (widened to whole intervals), not only of
    # the one asked
    accuracy, reviewed = None, {}
    if kind == "flows":
        accuracy = accuracy_report(db, camera, flows.params["start"], flows.params["end"])
        with db.transaction() as connection:
            reviewed = reviews.reviewed_share(connection, camera, flows.params["start"], flows.params["end"])
    elif kind == "accuracy":
        accuracy = accuracy_report(db, camera, start, end)
    table = {
        "summary": lambda: summary_table(flows_report(db, camera, start, end, minutes)),
        "flows": lambda: flows,
        "movements": lambda: movements_report(db, camera, start, end),
        "dwell": lambda: dwell_report(db, camera, start, end),
        "speeds": lambda: speeds_report(db, camera, start, end),
        "accuracy": lambda: _audited(accuracy).windows,
    }[kind]()
    cameras = sorted(set(table.column("camera_id")) | {v["camera_id"] for v in videos})
    heading = title or (TITLES[kind] + (f", camera {camera}" if camera else ""))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(heading)}</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(heading)}</h1>",
        f'<p class="meta">Period: {html.escape(_period(flows.params if kind in WIDENED else table.params))}'
        + (html.escape(widened(flows.params, t0, t1, minutes)) if kind in WIDENED else "")
        + "; "
        + (f"intervals of {minutes} min; " if kind in WIDENED else "")
        + "database "
        f"{html.escape(str(db.path))}; generated {utc_now():%Y-%m-%d %H:%M} UTC by traffic-job {__version__}. "
        "Times are UTC.</p>",
        _notes(kind, minutes, per),
    ]
    if table.params.get("dropped_speeds"):
        parts.append(
            f'<p class="meta">{table.params["dropped_speeds"]} crossings have no speed: measured faster than '
            "[analytics] max_speed_kmh (line_crossings.dropped_speed_kmh holds what was measured).</p>"
        )
    if kind == "speeds":
        parts.extend(f'<p class="meta">Warning: {html.escape(line)}.</p>' for line in speed_warning_lines(table.params))
    if not cameras:
        parts.append(f'<p class="empty">No data{" for camera " + html.escape(camera) if camera else ""}.</p>')
    if len(cameras) > 1:
        links = " | ".join(f'<a href="#{_anchor(c)}">{html.escape(c)}</a>' for c in cameras)
        parts.append(f"<p>Cameras: {links}</p>")
    for cam in cameras:
        cam_table = _of_camera(table, cam)
        parts.append(f'<section id="{_anchor(cam)}"><h2>Camera {html.escape(cam)}</h2>')
        if kind in WIDENED:
            cam_videos = [v for v in videos if v["camera_id"] == cam]
            parts.append(_overlap_note(cam_videos, flows.params.get("start"), flows.params.get("end")))
        if kind == "summary":
            parts += [
                "<h3>Summary</h3>",
                html_table(cam_table),
                "<h3>Trajectories</h3>",
                _trajectories_section(db, cam, [v for v in videos if v["camera_id"] == cam], t0, t1, max_tracks),
            ]
        elif kind == "flows":
            parts += [
                "<h3>Flows</h3>",
                _img(figure_png(flows_figure(cam_table, per)), f"flows of camera {cam}"),
                _reviewed_note(*reviewed.get(cam, (0, 0))),
                f"<details><summary>Flows table ({len(cam_table)} rows)</summary>{html_table(cam_table)}</details>",
                "<h3>Audited accuracy</h3>",
                _accuracy_section(_audited(accuracy), cam, detailed=False, still_counted=reviewed.get(cam, (0, 0))[0]),
            ]
        elif kind == "accuracy":
            parts += ["<h3>Audited accuracy</h3>", _accuracy_section(_audited(accuracy), cam, detailed=True)]
        elif kind == "movements":
            parts += [
                "<h3>Turning movements</h3>",
                _img(figure_png(od_figure(cam_table)), f"O-D matrix of camera {cam}") if cam_table.rows else "",
                html_table(cam_table),
            ]
        elif kind == "dwell":
            cam_times = [r for r in dwell_times if r["camera_id"] == cam]
            parts += [
                "<h3>Dwell</h3>",
                _img(figure_png(dwell_figure(cam_times, f"Dwell, camera {cam}")), f"dwell of camera {cam}"),
                html_table(cam_table),
            ]
        else:
            cam_speeds = [r for r in speeds if r["camera_id"] == cam]
            parts += [
                "<h3>Speeds</h3>",
                _img(figure_png(speeds_figure(cam_speeds, f"Speeds, camera {cam}")), f"speeds of camera {cam}"),
                html_table(cam_table),
            ]
        parts.append("</section>")
    parts.append("</body></html>")
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(parts), encoding="utf-8")
    return out
