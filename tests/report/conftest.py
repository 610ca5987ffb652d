"""Fixtures of the report tests: the hand-built database of ``report_builders``, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.store import Database

from .report_builders import build_database


@pytest.fixture(scope="session")
def report_db(tmp_path_factory: pytest.TempPathFactory) -> Database:
    """The database of :mod:`report_builders` (read-only for the tests)."""
    return build_database(Path(tmp_path_factory.mktemp("report")) / "traffic.duckdb")
