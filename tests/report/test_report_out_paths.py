"""``report --out``: a folder, an unwritable file or a missing folder is one line and exit 2, never a traceback
nor a folder made from a typo (``--create-dirs`` makes it on purpose)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli import main
from app.store import Database


def _report(db: Database, out: Path, *extra: str):
    return CliRunner().invoke(main, ["report", "flows", "--db", str(db.path), "--out", str(out), *extra])


def _assert_refused(result, *words: str) -> None:
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert all(w in lines[0] for w in words), lines[0]


def test_out_naming_a_folder(report_db: Database, tmp_path: Path) -> None:
    (tmp_path / "flows.csv").mkdir()
    _assert_refused(_report(report_db, tmp_path / "flows.csv"), "--out:", "is a folder")


def test_out_under_a_missing_folder_makes_none_unless_asked(report_db: Database, tmp_path: Path) -> None:
    out = tmp_path / "typo" / "flows.csv"
    _assert_refused(_report(report_db, out), "--out: folder", "does not exist", "--create-dirs")
    assert not out.parent.exists()
    made = _report(report_db, out, "--create-dirs")
    assert made.exit_code == 0, made.output
    assert out.is_file()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes any file whatever its mode")
def test_out_naming_an_unwritable_file(report_db: Database, tmp_path: Path) -> None:
    out = tmp_path / "flows.csv"
    out.write_text("")
    out.chmod(0o444)
    _assert_refused(_report(report_db, out), "--out:", "cannot be written")


def test_out_on_a_read_only_file_system_says_so(
    report_db: Database, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Root too is refused there, and "permission denied" would send the user after the file's mode."""
    read_only = tmp_path / "mnt"
    read_only.mkdir()
    real_access, real_statvfs = os.access, os.statvfs

    class _ReadOnly:
        f_flag = os.ST_RDONLY

    def access(path, mode: int) -> bool:
        return real_access(path, mode) and not (mode == os.W_OK and Path(path).is_relative_to(read_only))

    monkeypatch.setattr(os, "access", access)
    monkeypatch.setattr(os, "statvfs", lambda p: _ReadOnly() if Path(p) == read_only else real_statvfs(p))
    _assert_refused(_report(report_db, read_only / "flows.csv"), "--out:", "cannot be written (read-only file system)")
