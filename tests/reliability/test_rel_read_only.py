"""Readers open the database read-only: reports and ``db status`` work on a file the user cannot write, and
take no write lock (they run while another reader holds the file)."""

from __future__ import annotations

import errno
import shutil
import subprocess

import duckdb
import pytest
import sqlalchemy
from rel_support import run_cli, unprivileged

from app.errors import DatabaseError
from app.store.database import Database, cannot_write

READERS = [
    ["report", "flows"],
    ["report", "summary"],
    ["report", "speeds"],
    ["report", "dwell"],
    ["report", "movements"],
    ["report", "accuracy"],
    ["labels", "export"],
]


def _copy_for_an_unprivileged_cli(clean, tmp_path, mode: str):
    """Popen arguments of a CLI that file modes bind, and a copy of the clean database in a folder of its own;
    skips where modes cannot bind it (``mode``: what the test would chmod)."""
    try:
        privileges = unprivileged(tmp_path)
    except RuntimeError as exc:
        pytest.skip(f"running as root, where a chmod {mode} stays writable, and {exc}")
    folder = tmp_path / "nightly"
    folder.mkdir()
    db = folder / "traffic.duckdb"
    shutil.copy(clean.db, db)
    return privileges, folder, db


def test_reports_and_db_status_read_a_database_the_user_cannot_write(clean, tmp_path):
    privileges, folder, db = _copy_for_an_unprivileged_cli(clean, tmp_path, "444 file")
    db.chmod(0o444)
    folder.chmod(0o555)
    out = tmp_path / "out"
    out.mkdir()
    try:
        for command in READERS:
            result = run_cli([*command, "--db", str(db), "--out", str(out / f"{command[1]}.csv")], **privileges)
            assert result.returncode == 0, (command, result.stderr)
        result = run_cli(["report", "flows", "--db", str(db), "--out", str(out / "flows.html")], **privileges)
        assert result.returncode == 0, result.stderr
        status = run_cli(["db", "status", "--db", str(db)], **privileges)
        assert status.returncode == 0 and "done" in status.stdout, status.stderr
        train = run_cli(["classify", "train", "--db", str(db), "--out", str(out / "types.pt")], **privileges)
        assert train.returncode == 2 and "labelled tracks per label" in train.stderr, train.stderr  # read, not refused
    finally:
        folder.chmod(0o755)


def test_a_report_runs_while_another_reader_holds_the_database(clean, tmp_path):
    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    reader = duckdb.connect(str(db), read_only=True)  # as another report or a notebook would hold it
    try:
        result = run_cli(["report", "flows", "--db", str(db), "--out", str(tmp_path / "flows.csv")], timeout=300)
        status = run_cli(["db", "status", "--db", str(db)], timeout=300)
    finally:
        reader.close()
    assert result.returncode == 0 and result.wall_s < 30, result.stderr
    assert status.returncode == 0, status.stderr


def test_a_run_that_may_not_write_beside_the_database_is_one_line_and_changes_nothing(archive, clean, tmp_path):
    """DuckDB writes its log next to the file: in a folder the user cannot write, a run that must write (here
    with --force) fails in one line, exit 2, and leaves the file as it was."""
    privileges, folder, db = _copy_for_an_unprivileged_cli(clean, tmp_path, "555 folder")
    before = db.read_bytes()
    folder.chmod(0o555)
    try:
        result = run_cli(archive.process_args(db, "--force"), **privileges)
    finally:
        folder.chmod(0o755)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and lines[-1].startswith(f"error: {db}: cannot write the database"), result.stderr
    assert "Traceback" not in result.stderr and db.read_bytes() == before


def test_a_file_that_is_no_duckdb_database_is_one_line(tmp_path):
    """DuckDB opens a CSV file as a database of one table: a --db given a counts sheet by mistake is refused."""
    sheet = tmp_path / "counts.csv"
    sheet.write_text("start,end,line,direction,class,count\n")
    for command in (["db", "status"], ["report", "flows", "--out", str(tmp_path / "f.csv")]):
        result = run_cli([*command, "--db", str(sheet)])
        assert result.returncode == 2, (command, result.stderr)
        assert (
            result.stderr.strip()
            == f"error: {sheet}: not a DuckDB database file (--db names the .duckdb file the job writes)"
        )
    assert sheet.read_text() == "start,end,line,direction,class,count\n"


@pytest.mark.parametrize(
    "cause",
    [
        OSError(errno.EROFS, "Read-only file system"),
        duckdb.IOException('Cannot open "t.duckdb.wal": Read-only file system'),
    ],
    ids=["OSError", "DuckDB"],
)
def test_a_read_only_file_system_is_named_with_its_remedy(tmp_path, cause):
    """Root is refused there too, so "run as a user who may write" would be the wrong remedy."""
    error = str(cannot_write(tmp_path / "t.duckdb", cause))
    assert "mounted read-only: give a --db on a writable disk" in error and "run as a user" not in error
    denied = str(cannot_write(tmp_path / "t.duckdb", PermissionError(errno.EACCES, "Permission denied")))
    assert "run as a user who may write the file and its folder" in denied


def test_an_immutable_database_is_one_line_naming_chattr(clean, tmp_path):
    """`chattr +i` refuses root too; the writers that open the file (analyze, prune, audit import) printed DuckDB's
    raw "cannot open the database: IO Error ... Operation not permitted"."""
    db = tmp_path / "traffic.duckdb"
    shutil.copy(clean.db, db)
    made = subprocess.run(["chattr", "+i", str(db)], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mark a file immutable here: {made.stderr.strip()[:80] or 'chattr failed'}")
    try:
        result = run_cli(["analyze", "--db", str(db), "--zones", str(tmp_path), "--quiet"])
    finally:
        subprocess.run(["chattr", "-i", str(db)], check=True)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write the database" in lines[0] and "see lsattr, lift it with chattr" in lines[0]


def test_a_reader_refused_the_file_is_told_to_read_it_not_to_write_it(clean, tmp_path, monkeypatch):
    """A report by a user who may not read the database said "cannot write ... this transaction was rolled back"."""
    db = Database(clean.db, read_only=True)
    refused = sqlalchemy.exc.DBAPIError(
        "connect", None, duckdb.IOException(f'Cannot open file "{clean.db}": Permission denied')
    )

    def connect():
        raise refused

    monkeypatch.setattr(db._engine, "connect", connect)
    with pytest.raises(DatabaseError) as raised:
        db.run(lambda connection: None)
    assert str(raised.value).startswith(f"{clean.db}: cannot read the database (")
    assert str(raised.value).endswith("run as a user who may read the file") and "write" not in str(raised.value)
