"""Reports: events and flows from the database (through ``app.store``) into CSV, PNG and HTML (SPEC 2, 7).

- :mod:`~app.report.flows`: vehicles per interval, approach and class, a continuous series
- :mod:`~app.report.movements`: the origin-destination matrix per class
- :mod:`~app.report.dwell`: dwell statistics per zone and class
- :mod:`~app.report.speeds`: speed statistics (mean, p15, p50, p85, max) per approach and class
- :mod:`~app.report.summary`: totals per approach, peak hour and peak-hour factor
- :mod:`~app.report.accuracy`: the tool's counts against manual counts, and the confusion of reviewed crossings
- :mod:`~app.report.csv_writer`, :mod:`~app.report.plots`, :mod:`~app.report.html_report`: the writers
- :mod:`~app.report.zones_preview`: a camera file drawn over a frame
- :mod:`~app.report.render`: a stored video redrawn with its tracks, zones and live counts

The plotting writers (``write_png``, ``write_html``) load matplotlib on first use, so that importing the reports
for CSV output stays fast.

Every report returns a :class:`~app.report.table.ReportTable`; command-line values (camera, ``--from``, ``--to``,
``--interval``) are validated here (:class:`app.errors.ConfigError`) and reach SQL only as bound parameters.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from app.report.csv_writer import write_csv
from app.report.dwell import dwell_report
from app.report.flows import flows_report
from app.report.frames import grab_frame
from app.report.movements import movements_report
from app.report.render import RenderResult, render_video
from app.report.speeds import speeds_report
from app.report.summary import summary_report
from app.report.table import ReportTable
from app.report.timerange import parse_interval, parse_time
from app.report.zones_preview import preview_zones

if TYPE_CHECKING:
    from app.report.html_report import write_html
    from app.report.plots import write_png


@dataclass(frozen=True)
class Report:
    """One report of ``traffic-job report NAME``: the function that builds its table, the keywords it takes
    besides the database, camera and period (its options), and whether :func:`write_png` plots it."""

    build: Callable[..., ReportTable]
    options: tuple[str, ...] = ()
    plot: bool = False

    def table(
        self, db: Any, camera: str | None = None, start: Any = None, end: Any = None, **options: Any
    ) -> ReportTable:
        """The report's table; of ``options`` (what the command line offers every report) it takes its own."""
        own = {name: value for name, value in options.items() if name in self.options}
        return self.build(db, camera=camera, start=start, end=end, **own)


REPORTS = {
    "flows": Report(flows_report, ("interval_min", "only_recorded"), plot=True),
    "movements": Report(movements_report, plot=True),
    "dwell": Report(dwell_report),
    "speeds": Report(speeds_report),
    "summary": Report(summary_report, ("interval_min",)),
}
"""Report name (``traffic-job report NAME``) -> :class:`Report`."""

__all__ = [
    "REPORTS",
    "RenderResult",
    "Report",
    "ReportTable",
    "dwell_report",
    "flows_report",
    "grab_frame",
    "movements_report",
    "parse_interval",
    "parse_time",
    "preview_zones",
    "render_video",
    "speeds_report",
    "summary_report",
    "write_csv",
    "write_html",
    "write_png",
]


def __getattr__(name: str) -> Any:
    """The plotting writers, imported on first use (matplotlib takes about a second to import)."""
    if name == "write_html":
        from app.report.html_report import write_html

        return write_html
    if name == "write_png":
        from app.report.plots import write_png

        return write_png
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
