"""Reports as CSV: a header row with the report's columns, then its rows (what spreadsheets and other tools read)."""

from __future__ import annotations

import csv
from datetime import datetime
from pathlib import Path
from typing import Any

from app.report.table import ReportTable


def format_value(value: Any) -> str:
    """A cell as text: times as ``YYYY-MM-DD HH:MM:SS``, None as empty, numbers as Python writes them."""
    if value is None:
        return ""
    if isinstance(value, datetime):
        return value.isoformat(sep=" ")
    return str(value)


def write_csv(table: ReportTable, path: str | Path) -> Path:
    """Write ``table`` to ``path`` as comma-separated UTF-8 with a header (written even without rows)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(table.columns)
        for row in table.rows:
            writer.writerow([format_value(value) for value in row])
    return path
