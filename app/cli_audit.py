"""``traffic-job audit import``, ``traffic-job labels import|export`` and ``traffic-job report accuracy``: what a
person counted or labelled, in and out, and the tool's counts audited against it.

Thin wrappers like the rest of the command line; ``app.cli`` registers the groups (``main.add_command(audit)``,
``main.add_command(labels)``) and hands ``report accuracy`` to :func:`report_accuracy`. A user mistake, a bad CSV
row included, is one line on stderr and exit code 2.
"""

from __future__ import annotations

import getpass
from datetime import UTC, datetime
from pathlib import Path

import click

from app.cli_common import check_output_file, emit, reports_errors
from app.errors import ConfigError

_FILE = click.Path(exists=True, dir_okay=False, path_type=Path)
_PATH = click.Path(path_type=Path)


@click.group()
def audit() -> None:
    """Manual counts to audit the tool's counts against (see `traffic-job report accuracy`)."""


@audit.command("import")
@click.argument("csv_file", type=_FILE)
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--camera", required=True, help="Camera the counts were made at (a camera of the database).")
@click.option("--line", help="Count line of every row, for a file without a line column.")
@click.option(
    "--timezone",
    "zone",
    help="Time zone of times without an offset: Europe/Rome, +02:00 (default UTC, as the store keeps times).",
)
@click.option(
    "--movement",
    "movement_names",
    multiple=True,
    metavar="NAME=FROM->TO",
    help="A count board's name of a turning movement (NBL, SB-T) and the zones it goes between, e.g. "
    "NBL=south->west; repeat for each name the file uses.",
)
@click.option(
    "--ignore-column",
    "ignore",
    multiple=True,
    metavar="NAME",
    help="A column of the file to leave unread (notes, weather, an observer's name); repeat for each. Any other "
    "column the layouts above do not name is refused, so that no count is left behind.",
)
@reports_errors
def audit_import(
    csv_file: Path,
    database: Path,
    camera: str,
    line: str | None,
    zone: str | None,
    movement_names: tuple[str, ...],
    ignore: tuple[str, ...],
) -> None:
    """Import the manual counts of CSV_FILE (a tally board's or count app's export) for CAMERA: counts at count
    lines, or turning-movement counts.

    \b
    A header row, then one row per interval. Columns, by header name (any order, any case):
      start       interval start, ISO 8601 (no offset: UTC, or --timezone)   also interval_start, from, time
      date        optional: the day, when start and end are times of day (07:00; 24:00 is midnight)
      end         interval end, ISO 8601, after start                        also interval_end, to
      minutes     instead of end: the interval's length in minutes, e.g. 15  also interval_min
      line        a count line of the camera file (or --line for every row)  also line_id
      direction   a direction name of that line, or all (no column: all)     also dir
      class       car, bus, truck, van, motorcycle, bicycle, or all          also vehicle_class, type
      count       vehicles counted, a whole number >= 0                      also vehicles, volume
      car,van,... (wide) a count column per class, and total for all classes, instead of class and count
      camera      optional: must name CAMERA on every row
    Spaces in names read as underscores (Start Time = start_time). Any other column is refused (so that no count
    is left unread) unless --ignore-column names it. Comma, semicolon or tab separated. Examples:
      start,end,line,direction,class,count
      2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,41
    \b
      start,minutes,line,direction,car,van,truck,bus
      2024-05-06T07:00,15,main_road,southbound,41,3,1,0

    \b
    Turning movements (origin -> destination polygons of the camera file) instead of line and direction:
      movement    FROM->TO, e.g. north->south                 also turning_movement, turn
      from, to    origin and destination zone (when start and end are named otherwise; also origin, destination)
      north->south,north->east,... (wide) a count column per movement, with a class column or none (all)
    Examples:
      start,end,movement,class,count
      2024-05-06T07:00,2024-05-06T07:15,north->south,car,41
    \b
      start,minutes,class,NBL,NBT  (with --movement NBL=south->west --movement NBT=south->north)
      2024-05-06T07:00,15,car,12,30

    A row with the same camera, line (or movement), direction, class and interval as a stored one replaces it. A
    bad row (time, count, line, direction, movement or class, an end not after its start, a missing column) is one
    error naming the row (the header is row 1) and the column, and nothing from the file is imported. An end of
    00:00 after a start on the same date is the midnight after; 24:00 is too.
    """

    from app.audit.manual_counts import import_manual_counts, parse_movement_names, parse_timezone

    tz = parse_timezone(zone) if zone is not None else UTC
    names = parse_movement_names(movement_names)
    result = import_manual_counts(database, csv_file, camera, line, tz, names, ignore)
    what = ("turning-movement count" if result.movements else "manual count") + ("s" if result.rows != 1 else "")
    assert result.first_start is not None and result.last_end is not None  # a file without a row is refused
    replaced = ""
    if result.replaced:
        replaced = f"; {result.replaced} of them replaced stored counts of the same windows"
        replaced += f", {result.changed} with another count" if result.changed else ", all with the same count"
    click.echo(
        f"{csv_file}: {result.rows} {what} for camera {camera}, {_when(result.first_start)} to "
        f"{_when(result.last_end)} -> {database}{replaced}"
    )
    if result.overlapping:
        click.echo(
            f"note: {result.overlapping} stored count(s) of the same places and classes overlap the file's windows "
            "without being them (another interval length?): both are kept, and `report accuracy` adds them up. "
            f"`traffic-job audit list --db {database} --camera {camera}` shows where they came from, "
            "`audit delete` removes a source",
            err=True,
        )


@audit.command("list")
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--camera", help="Only this camera.")
@click.option("--json", "as_json", is_flag=True)
@reports_errors
def audit_list(database: Path, camera: str | None, as_json: bool) -> None:
    """The stored manual counts, per camera and source (a file's name, or tally): rows, vehicles, the windows'
    span and when they were imported."""
    from app.report.source import open_database
    from app.store import audits, report_queries

    db = open_database(database)
    with db.transaction() as connection:
        report_queries.check_camera(connection, camera)
        rows = audits.manual_count_sources(connection, camera)
    lines = [f"{'camera':<12} {'kind':<8} {'source':<24} {'rows':>6} {'vehicles':>8}  windows            imported"]
    for r in rows:
        lines.append(
            f"{r['camera_id']:<12} {r['kind']:<8} {r['source'][:24]:<24} {r['rows']:>6} {r['vehicles']:>8}  "
            f"{_when(r['first_start'])} to {_when(r['last_end'])}  {r['imported_at']:%Y-%m-%d %H:%M}"
        )
    if not rows:
        lines.append("no manual counts (import some with `traffic-job audit import`)")
    emit(as_json, [dict(r, first_start=str(r["first_start"]), last_end=str(r["last_end"]),
                        imported_at=str(r["imported_at"])) for r in rows], "\n".join(lines))  # fmt: skip


@audit.command("delete")
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--camera", required=True, help="The camera whose manual counts go.")
@click.option("--source", help="Only those of this source (as `audit list` shows it: the file's name, or tally).")
@click.option("--from", "start", help="Only windows starting at or after this time (ISO 8601, UTC).")
@click.option("--to", "end", help="Only windows starting before this time (ISO 8601; a bare date includes it).")
@reports_errors
def audit_delete(database: Path, camera: str, source: str | None, start: str | None, end: str | None) -> None:
    """Delete a camera's manual counts (line and turning-movement), of one source or all, in one transaction: an
    import made with the wrong --timezone, or one that duplicates another at another interval length."""
    from app.report.source import report_period
    from app.store import audits, report_queries
    from app.store.database import Database, require_database_file

    t0, t1 = report_period(start, end)
    require_database_file(database, "import manual counts into it first")
    db = Database(database)
    db.check_schema()
    with db.transaction() as connection:
        report_queries.check_camera(connection, camera)
        known = {r["source"] for r in audits.manual_count_sources(connection, camera)}
        if source is not None and source not in known:
            listed = ", ".join(sorted(known)) or "none"
            raise ConfigError(f"--source: camera {camera!r} has no manual counts from {source!r} (it has: {listed})")
        deleted = audits.delete_manual_counts(connection, camera, source, t0, t1)
    click.echo(f"deleted {deleted} manual count(s) of camera {camera}" + (f" from {source}" if source else ""))


def _when(moment: datetime) -> str:
    """A window's start or end as the import summary prints it: to the minute, or to the second where it has some."""
    return (
        f"{moment:%Y-%m-%d %H:%M}" if moment.second == 0 and moment.microsecond == 0 else f"{moment:%Y-%m-%d %H:%M:%S}"
    )


@click.group()
def labels() -> None:
    """Track labels (vehicle types) as CSV `video,track_id,class`: the labels the labelling page writes."""


@labels.command("import")
@click.argument("csv_file", type=_FILE)
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--user", help="Name stored with each label (default: the login name).")
@reports_errors
def labels_import(csv_file: Path, database: Path, user: str | None) -> None:
    """Store the labels of CSV_FILE, columns video,track_id,class, as the labelling page would.

    \b
    video     the video's stored path (as `labels export` writes it) or its file name
    track_id  the stored track's id
    class     car, van, truck, bus, other or skip

    Each replaces the track's label. A bad row (unknown video or track, unknown class, a track twice) is one error
    naming the row and the column, and nothing from the file is stored. `classify train` learns from them.
    """
    from app.audit.labels_csv import import_labels

    n = import_labels(database, csv_file, user or getpass.getuser())
    click.echo(f"{csv_file}: {n} label{'s' if n != 1 else ''} -> {database}")


@labels.command("export")
@click.option("--db", "database", type=_PATH, default=Path("traffic.duckdb"), show_default=True)
@click.option("--out", type=_PATH, required=True, help="CSV file to write (video,track_id,class).")
@reports_errors
def labels_export(database: Path, out: Path) -> None:
    """Write the labels that still belong to their stored track, the video as its stored path."""
    from app.audit.labels_csv import export_labels

    check_output_file(out, "--out")
    n = export_labels(database, out)
    click.echo(f"wrote {out} ({n} label{'s' if n != 1 else ''})")


def report_accuracy(
    database: Path,
    camera: str | None,
    start: str | None,
    end: str | None,
    out: Path | None,
    fmt: str | None,
    as_json: bool,
    create_dirs: bool,
) -> None:
    """``traffic-job report accuracy``: the windows table to ``out`` (.csv) or the whole report (.html), and the
    totals and confusion on stdout (``--json``: all three tables, with ``out`` or without it)."""
    from app.report.accuracy import accuracy_report, format_accuracy, without_empty_places
    from app.report.csv_writer import write_csv
    from app.report.html_report import write_html

    if out is None:
        if not as_json:
            raise click.UsageError("Missing option '--out' (report accuracy without it needs --json)")
        emit(True, accuracy_report(database, camera, start, end).to_json(), "")
        return
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".html"):
        raise ConfigError(f"--out: {out} must end in .csv or .html (report accuracy writes no plot)")
    if fmt is not None and f".{fmt}" != suffix:
        raise ConfigError(f"--format {fmt}: report accuracy writes what --out ends in ({out})")
    check_output_file(out, "--out", create_dirs)
    report = accuracy_report(database, camera, start, end)
    if suffix == ".html":
        write_html(database, out, "accuracy", camera=camera, start=start, end=end)
    else:
        write_csv(without_empty_places(report.windows, lines=False), out)
    emit(as_json, report.to_json(), f"{format_accuracy(report)}\nwrote {out} ({len(report.windows)} windows)")
