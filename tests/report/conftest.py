"""Fixtures of the report tests: the hand-built database of ``report_builders``, built once per session."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from app.store import Database

from .report_builders import build_database


@pytest.fixture(scope="session")
def report_db(tmp_path_factory: pytest.TempPathFactory) -> Database:
    """The database of :mod:`report_builders` (read-only for the tests)."""
    return build_database(Path(tmp_path_factory.mktemp("report")) / "traffic.duckdb")


@pytest.fixture
def db(report_db: Database, tmp_path: Path) -> Database:
    """A copy of :func:`report_db` a test may write to (manual counts, reviews)."""
    path = tmp_path / "traffic.duckdb"
    shutil.copyfile(report_db.path, path)
    return Database(path, lock_timeout_s=10)
