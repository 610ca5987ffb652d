"""Fixtures of the store tests: a migrated database file in a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.store import Database


@pytest.fixture
def db(tmp_path: Path) -> Database:
    database = Database(tmp_path / "traffic.duckdb", lock_timeout_s=5)
    database.ensure_schema()
    return database
