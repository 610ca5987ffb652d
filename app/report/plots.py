"""Report plots as PNG: flows over time per approach and class, the O-D heat map, dwell and speed histograms
(matplotlib, Agg).

Figures are built with matplotlib's object API on the Agg canvas, never through ``pyplot``, so that no global
backend or figure state is touched and plotting works without a display. Flows have one panel per camera, line
and direction (summing the approaches of a camera would hide which way the traffic went); the O-D heat map one
per camera.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.dates import AutoDateLocator, ConciseDateFormatter
from matplotlib.figure import Figure

from app.report.colors import class_hex
from app.report.table import CLASS_COLUMNS, ReportTable


def figure_png(figure: Figure, dpi: int = 100) -> bytes:
    """The figure rendered as PNG bytes."""
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    return buffer.getvalue()


def _cameras(table: ReportTable) -> list[str]:
    return sorted(set(table.column("camera_id")))


def _panels(n: int, height: float, width: float = 10.0) -> tuple[Figure, list[Axes]]:
    figure = Figure(figsize=(width, height * max(n, 1)), layout="constrained")
    axes = figure.subplots(max(n, 1), 1, squeeze=False)[:, 0]
    return figure, list(axes)


def _empty(ax: Axes, title: str, message: str) -> None:
    ax.set_title(title)
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes, color="#666666")
    ax.set_xticks([])
    ax.set_yticks([])


FLOW_UNITS = ("hour", "interval")
"""How flow plots scale counts: vehicles per hour of recorded video, or vehicles per interval as counted."""


def _every_interval(rows: Sequence[dict[str, Any]], step: timedelta) -> list[dict[str, Any]]:
    """``rows`` (sorted by interval) with a row of no video for each interval missing between the first and the
    last."""
    by_start = {r["interval_start"]: r for r in rows}
    filled, start = [], rows[0]["interval_start"]
    while start <= rows[-1]["interval_start"]:
        filled.append(by_start.get(start) or {name: 0 for name in (*CLASS_COLUMNS, "total")} | {
            "interval_start": start, "video_min": 0.0})  # fmt: skip
        start += step
    return filled


def plot_flows(ax: Axes, records: Sequence[dict[str, Any]], title: str, interval_min: int, per: str = "hour") -> None:
    """One approach's flows per class and their total, as steps, with the video coverage of each interval.

    records: flows-table rows of one camera, line and direction. per: ``"hour"`` scales each interval's count to
    vehicles per hour of the video it had (``count * 60 / video_min``), so a 33 s clip does not read as a
    quarter hour of traffic; ``"interval"`` plots the counts themselves. The grey steps (right axis) are the
    share of each interval that had video; intervals without any are hatched and have no flow.
    """
    if per not in FLOW_UNITS:
        raise ValueError(f"per must be one of {FLOW_UNITS}, got {per!r}")
    rows = sorted(records, key=lambda r: r["interval_start"])
    if not rows:
        _empty(ax, title, "no intervals")
        return
    step = timedelta(minutes=interval_min)
    rows = _every_interval(rows, step)  # --only-recorded leaves the unrecorded out: draw them as gaps, not steps
    starts = [r["interval_start"] for r in rows]
    x = [*starts, starts[-1] + step]
    counts = np.array([[r[name] for name in (*CLASS_COLUMNS, "total")] for r in rows], np.float64)
    video_min = np.array([float(r["video_min"] or 0.0) for r in rows])
    recorded = video_min > 0
    if per == "hour":
        values = np.where(recorded[:, None], counts * 60.0 / np.where(recorded, video_min, 1.0)[:, None], np.nan)
    else:
        values = np.where(recorded[:, None], counts, np.nan)
    for i, name in enumerate(CLASS_COLUMNS):
        if name == "unknown" and not np.nansum(values[:, i]):
            continue
        ax.stairs(values[:, i], x, label=name, color=class_hex(name), linewidth=1.6)
    ax.stairs(values[:, -1], x, label="total", color="black", linewidth=1.2, linestyle="--")
    coverage = ax.twinx()
    coverage.stairs(100.0 * video_min / interval_min, x, fill=True, color="#bbbbbb", alpha=0.35, zorder=0)
    coverage.set_ylim(0, 100)
    coverage.set_ylabel("video in interval (%)", color="#777777")
    ax.set_zorder(coverage.get_zorder() + 1)
    ax.patch.set_visible(False)
    for s, has_video in zip(starts, recorded):
        if not has_video:
            ax.axvspan(s, s + step, facecolor="#eeeeee", edgecolor="#999999", hatch="///", linewidth=0)
    ax.set_title(title)
    ax.set_ylabel("vehicles / hour of video" if per == "hour" else f"vehicles / {interval_min} min")
    ax.set_ylim(bottom=0, top=max(1.0, float(np.nanmax(values, initial=0.0))) * 1.15)
    locator = AutoDateLocator()
    ax.xaxis.set_major_locator(locator)
    ax.xaxis.set_major_formatter(ConciseDateFormatter(locator))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", ncols=3, fontsize="small")


def flows_figure(flows: ReportTable, per: str = "hour") -> Figure:
    """One panel per camera, line and direction of a flows table (see :func:`plot_flows`)."""
    records = flows.records()
    approaches = list(dict.fromkeys((r["camera_id"], r["line_id"], r["direction"]) for r in records))  # table order
    figure, axes = _panels(len(approaches), 3.0)
    minutes = int(flows.params.get("interval_min", 15))
    if not approaches:
        _empty(axes[0], "Flows", "no count line with data")
        return figure
    for ax, (camera, line, direction) in zip(axes, approaches):
        rows = [r for r in records if (r["camera_id"], r["line_id"], r["direction"]) == (camera, line, direction)]
        plot_flows(ax, rows, f"Flows, camera {camera}, {line} {direction}", minutes, per)
    return figure


def speeds_figure(speeds: Sequence[dict[str, Any]], title: str) -> Figure:
    """Histograms of crossing speeds, one panel per line and direction, stacked by class, with the 85th
    percentile (v85) marked by a red line and the median by a dashed one.

    speeds: :func:`app.store.report_queries.crossing_speeds` rows of one camera.
    """
    approaches = sorted({(r["line_id"], r["direction"]) for r in speeds}, key=lambda a: (a[0], a[1] or ""))
    figure, axes = _panels(len(approaches), 2.8, width=8.0)
    if not approaches:
        _empty(axes[0], title, "no crossing with a speed (is the camera calibrated?)")
        return figure
    for ax, (line, direction) in zip(axes, approaches):
        rows = [r for r in speeds if (r["line_id"], r["direction"]) == (line, direction)]
        kmh = np.array([r["speed_kmh"] for r in rows], np.float64)
        bins = np.arange(np.floor(kmh.min() / 5) * 5, np.ceil(kmh.max() / 5) * 5 + 5.0, 5.0)
        _class_histogram(ax, rows, "speed_kmh", bins)
        p50, p85 = np.percentile(kmh, [50, 85])
        ax.axvline(p85, color="#d62728", linewidth=2, label=f"v85 {p85:.1f} km/h")
        ax.axvline(p50, color="#333333", linewidth=1.2, linestyle="--", label=f"median {p50:.1f} km/h")
        ax.set_title(f"{title}: {line} {direction} ({len(kmh)} vehicles)")
        ax.set_xlabel("speed at the line (km/h)")
        ax.set_ylabel("vehicles")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return figure


def _class_histogram(ax: Axes, rows: Sequence[dict[str, Any]], value: str, bins: np.ndarray) -> None:
    """A histogram of ``row[value]`` stacked by class (report order; other class names count as unknown)."""
    groups = [
        (name, [r[value] for r in rows if (r["class"] if r["class"] in CLASS_COLUMNS else "unknown") == name])
        for name in CLASS_COLUMNS
    ]
    groups = [(name, values) for name, values in groups if values]
    ax.hist(
        [v for _, v in groups],
        bins=bins.tolist(),
        stacked=True,
        label=[n for n, _ in groups],
        color=[class_hex(n) for n, _ in groups],
    )


def plot_od(ax: Axes, records: Sequence[dict[str, Any]], title: str) -> None:
    """The O-D matrix as a heat map: origins as rows, destinations as columns, totals written in the cells."""
    origins = sorted({r["from_zone"] or "?" for r in records})
    destinations = sorted({r["to_zone"] or "?" for r in records})
    if not origins or not destinations:
        _empty(ax, title, "no origin or destination zones")
        return
    matrix = np.zeros((len(origins), len(destinations)), np.int64)
    for r in records:
        matrix[origins.index(r["from_zone"] or "?"), destinations.index(r["to_zone"] or "?")] += r["total"]
    image = ax.imshow(matrix, cmap="YlOrRd", vmin=0, vmax=max(1, int(matrix.max())), aspect="auto")
    ax.figure.colorbar(image, ax=ax, label="vehicles")
    ax.set_xticks(range(len(destinations)), destinations, rotation=30, ha="right")
    ax.set_yticks(range(len(origins)), origins)
    ax.set_xlabel("destination")
    ax.set_ylabel("origin")
    threshold = matrix.max() / 2
    for (i, j), value in np.ndenumerate(matrix):
        ax.text(j, i, str(value), ha="center", va="center", color="white" if value > threshold else "black")
    ax.set_title(title)


def od_figure(movements: ReportTable) -> Figure:
    """One O-D heat map per camera of a movements table."""
    cameras = _cameras(movements)
    figure, axes = _panels(len(cameras), 3.6, width=7.0)
    records = movements.records()
    panels: list[str | None] = [*cameras] or [None]
    for ax, camera in zip(axes, panels):
        rows = [r for r in records if r["camera_id"] == camera]
        plot_od(ax, rows, f"Origin-destination matrix, camera {camera}" if camera else "Origin-destination matrix")
    return figure


def dwell_figure(dwell_times: Sequence[dict[str, Any]], title: str) -> Figure:
    """Histograms of completed dwell times, one panel per zone, stacked by class.

    dwell_times: :func:`app.store.report_queries.dwell_times` rows of one camera.
    """
    zones = sorted({r["zone_id"] for r in dwell_times})
    figure, axes = _panels(len(zones), 2.6, width=8.0)
    if not zones:
        _empty(axes[0], title, "no completed visit of a dwell zone")
        return figure
    for ax, zone in zip(axes, zones):
        rows = [r for r in dwell_times if r["zone_id"] == zone]
        seconds = np.array([r["dwell_s"] for r in rows], np.float64)
        bins = np.histogram_bin_edges(seconds, bins=min(30, max(5, len(seconds) // 3)))
        _class_histogram(ax, rows, "dwell_s", bins)
        ax.set_title(f"{title}: {zone} ({len(seconds)} visits)")
        ax.set_xlabel("dwell (s)")
        ax.set_ylabel("visits")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return figure


def write_png(table: ReportTable, path: str | Path, per: str = "hour") -> Path:
    """A plot of a report as PNG: flows per approach over time (flows), or the O-D heat map (movements).

    Raises ValueError for the other kinds, which have no single natural plot (the HTML report shows them).
    """
    if table.kind == "flows":
        figure = flows_figure(table, per)
    elif table.kind == "movements":
        figure = od_figure(table)
    else:
        raise ValueError(f"no PNG plot for a {table.kind} report (use flows or movements, or the HTML report)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(figure_png(figure))
    return path
