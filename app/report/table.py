"""The value every report returns: a titled table with fixed columns, written as CSV, PNG or HTML."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from app import CLASS_NAMES, UNKNOWN_CLASS

CLASS_COLUMNS: tuple[str, ...] = (*CLASS_NAMES, UNKNOWN_CLASS)
"""A count column per class (car, bus, truck, van) and one for tracks of unknown class, before ``total``."""

REPORT_KINDS: tuple[str, ...] = ("flows", "movements", "dwell", "speeds", "summary", "accuracy")


@dataclass(frozen=True)
class ReportTable:
    """Rows of one report.

    kind: one of :data:`REPORT_KINDS`. columns: the column names, in CSV order. rows: one tuple per row, values
    in column order (str, int, float, datetime or None). params: what the report was asked for (camera, start,
    end, interval_min), for titles.

    Example::

        table = flows_report("traffic.duckdb", camera="c010", interval_min=15)
        for row in table.records():
            print(row["interval_start"], row["total"])
    """

    kind: str
    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    params: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if self.kind not in REPORT_KINDS:
            raise ValueError(f"unknown report kind {self.kind!r} (expected one of {', '.join(REPORT_KINDS)})")
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ValueError(f"{self.kind} row {row!r} has {len(row)} values for {len(self.columns)} columns")

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[tuple[Any, ...]]:
        return iter(self.rows)

    def records(self) -> list[dict[str, Any]]:
        """The rows as dicts keyed by column name."""
        return [dict(zip(self.columns, row)) for row in self.rows]

    def column(self, name: str) -> list[Any]:
        """All values of one column."""
        i = self.columns.index(name)
        return [row[i] for row in self.rows]


def class_order(name: str | None) -> int:
    """Sort key of a class name: :data:`CLASS_COLUMNS` order, any other name (or None) after them."""
    return CLASS_COLUMNS.index(name) if name in CLASS_COLUMNS else len(CLASS_COLUMNS)


def shown_minutes(minutes: float) -> float:
    """Minutes of video as the reports show them (``video_min``): two decimals, and never 0.0 where there is some
    video, which reads as "no recording" (0.2 s at the end of an interval holding a crossing showed 0.0)."""
    return max(round(minutes, 2), 0.01) if minutes > 0 else 0.0


def class_counts(per_class: dict[str, int]) -> tuple[int, ...]:
    """Counts in :data:`CLASS_COLUMNS` order followed by their total; any other class name counts as unknown."""
    known = {name: int(per_class.get(name, 0)) for name in CLASS_NAMES}
    unknown = sum(int(n) for name, n in per_class.items() if name not in CLASS_NAMES)
    values = (*known.values(), unknown)
    return (*values, sum(values))
