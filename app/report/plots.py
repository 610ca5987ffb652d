"""Report plots as PNG: flows over time per class, the O-D heat map and dwell histograms (matplotlib, Agg).

Figures are built with matplotlib's object API on the Agg canvas, never through ``pyplot``, so that no global
backend or figure state is touched and plotting works without a display. One panel per camera.
"""

from __future__ import annotations

import io
from collections import defaultdict
from collections.abc import Sequence
from datetime import datetime, timedelta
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


def plot_flows(ax: Axes, records: Sequence[dict[str, Any]], title: str, interval_min: int) -> None:
    """Vehicles per interval per class (summed over the approaches) and their total, as steps.

    Intervals without any processed video are shaded, so that gaps in recording do not read as empty roads.
    """
    per_interval: dict[datetime, np.ndarray] = defaultdict(lambda: np.zeros(len(CLASS_COLUMNS) + 1, np.int64))
    covered: dict[datetime, float] = {}
    for r in records:
        per_interval[r["interval_start"]] += [r[name] for name in (*CLASS_COLUMNS, "total")]
        covered[r["interval_start"]] = r["video_min"]
    if not per_interval:
        _empty(ax, title, "no intervals")
        return
    starts = sorted(per_interval)
    step = timedelta(minutes=interval_min)
    x = [*starts, starts[-1] + step]
    values = np.stack([per_interval[s] for s in starts])
    for i, name in enumerate(CLASS_COLUMNS):
        if name == "unknown" and not values[:, i].any():
            continue
        ax.stairs(values[:, i], x, label=name, color=class_hex(name), linewidth=1.6)
    ax.stairs(values[:, -1], x, label="total", color="black", linewidth=1.2, linestyle="--")
    for s in starts:
        if covered.get(s, 0) == 0:
            ax.axvspan(s, s + step, color="#dddddd", linewidth=0, zorder=0)
    ax.set_title(title)
    ax.set_ylabel(f"vehicles / {interval_min} min")
    ax.set_ylim(bottom=0)
    locator = AutoDateLocator()
    ax.xaxis.set_major_locator(locator)
    ax.xaxis.set_major_formatter(ConciseDateFormatter(locator))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", ncols=3, fontsize="small")


def flows_figure(flows: ReportTable) -> Figure:
    """One flows panel per camera of a flows table."""
    cameras = _cameras(flows)
    figure, axes = _panels(len(cameras), 3.2)
    records = flows.records()
    minutes = int(flows.params.get("interval_min", 15))
    for ax, camera in zip(axes, cameras or [None]):
        rows = [r for r in records if r["camera_id"] == camera]
        plot_flows(ax, rows, f"Flows, camera {camera}" if camera else "Flows", minutes)
    return figure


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
    for ax, camera in zip(axes, cameras or [None]):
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
        groups = [(name, [r["dwell_s"] for r in rows if (r["class"] if r["class"] in CLASS_COLUMNS else "unknown")
                          == name]) for name in CLASS_COLUMNS]
        groups = [(name, values) for name, values in groups if values]
        ax.hist([v for _, v in groups], bins=bins, stacked=True, label=[n for n, _ in groups],
                color=[class_hex(n) for n, _ in groups])
        ax.set_title(f"{title}: {zone} ({len(seconds)} visits)")
        ax.set_xlabel("dwell (s)")
        ax.set_ylabel("visits")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return figure


def write_png(table: ReportTable, path: str | Path) -> Path:
    """A plot of a report as PNG: flows over time per class (flows), or the O-D heat map (movements).

    Raises ValueError for the other kinds, which have no single natural plot (the HTML report shows them).
    """
    if table.kind == "flows":
        figure = flows_figure(table)
    elif table.kind == "movements":
        figure = od_figure(table)
    else:
        raise ValueError(f"no PNG plot for a {table.kind} report (use flows or movements, or the HTML report)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(figure_png(figure))
    return path
