"""Fixtures of the audit tests: a fresh copy of the report tests' hand-built database, which the tests write to."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from report.report_builders import build_database

from app.store import Database


@pytest.fixture(scope="session")
def _built_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_database(tmp_path_factory.mktemp("audit") / "traffic.duckdb").path


@pytest.fixture
def audit_db(_built_db: Path, tmp_path: Path) -> Database:
    """A copy of the database of :mod:`report.report_builders`: camera c010 (line main_road, southbound and
    northbound; tracks 1-3 stored, crossing southbound at 07:02 car, 07:05 car, 07:10 bus), c020 (no camera file,
    one crossing of ``bridge``)."""
    path = tmp_path / "traffic.duckdb"
    shutil.copyfile(_built_db, path)
    return Database(path, lock_timeout_s=10)
