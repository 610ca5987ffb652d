"""``traffic-job db prune``: drop old track points, keep the tracks and events (see :mod:`app.store.prune`).

``app.cli`` registers it in the ``db`` group: ``db.add_command(db_prune)``.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import click

from app.cli_common import emit, reports_errors
from app.errors import ConfigError

LOST = (
    "These videos can no longer be re-analysed: `analyze`, `process` after a camera-file or analytics change and "
    "`classify apply` skip them and keep their events as they are; `process --force` re-detects them while their "
    "video files exist. Their trajectories are gone from `traffic-job render`, the ui and the summary report."
)


def _cutoff(value: str) -> datetime:
    from app.store.times import naive_utc

    try:
        return naive_utc(datetime.fromisoformat(value))
    except ValueError:
        raise ConfigError(f"--points-before: {value!r} is not an ISO 8601 date or date/time") from None


@click.command("prune")
@click.option(
    "--points-before",
    "before",
    required=True,
    metavar="DATE",
    help="Delete the track points of videos whose tracks all ended before DATE (ISO 8601, UTC).",
)
@click.option(
    "--db", "database", type=click.Path(exists=True, path_type=Path), default=Path("traffic.duckdb"), show_default=True
)
@click.option("--dry-run", is_flag=True, help="Only say what would be deleted.")
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def db_prune(before: str, database: Path, dry_run: bool, as_json: bool) -> None:
    """Delete old track points in one transaction; tracks, crossings, visits, movements and speeds stay.

    Counts, flows, speeds and reports still work for those videos; re-analysis from their tracks does not.
    """
    from app.store.database import Database
    from app.store.prune import prune_points

    cutoff = _cutoff(before)
    store = Database(database)
    store.ensure_schema()
    pruned = store.run(prune_points, cutoff, dry_run)
    verb = "would delete" if dry_run else "deleted"
    text = f"{database}: {verb} {pruned.points:,} track points of {pruned.videos} video(s)"
    if pruned.videos:
        text += (
            f" recorded {pruned.first_recorded:%Y-%m-%d %H:%M} to {pruned.last_recorded:%Y-%m-%d %H:%M} UTC "
            f"(every track ended before {cutoff:%Y-%m-%d %H:%M}); their tracks and events stay.\n{LOST}"
        )
    payload = {"database": str(database), "before": cutoff, "dry_run": dry_run, **pruned.__dict__,
               "consequence": LOST if pruned.videos else ""}  # fmt: skip
    emit(as_json, payload, text)
