"""A processed synthetic scene (vans stored as cars) and the UI application over it; a copy with heavy crossings
for the review page."""

from __future__ import annotations

import shutil
from pathlib import Path

import duckdb
import pytest

from app.config import UiConfig
from app.ui.server import create_app
from tests.classify.scene_db import SceneDatabase, scene_database

TOKEN = "test-token"
HEAVY = {5: "van", 7: "bus", 11: "truck"}
"""Crossings (by time order, 0-based) re-classed in the review database, standing in for a detector's heavy calls."""


def sql(database: Path, statement: str, *args) -> list[tuple]:
    """Run one statement on a DuckDB file (bound ``args``) and return its rows."""
    connection = duckdb.connect(str(database))
    try:
        return connection.execute(statement, list(args)).fetchall()
    finally:
        connection.close()


@pytest.fixture(scope="session")
def ui_scene(tmp_path_factory) -> SceneDatabase:
    return scene_database(tmp_path_factory.mktemp("ui_scene"), duration_s=20.0, seed=3)


@pytest.fixture()
def ui_dirs(ui_scene: SceneDatabase, tmp_path: Path) -> tuple[Path, Path]:
    """A fresh copy of the scene's database and zones folder (the example camera files beside synth.yaml)."""
    database = tmp_path / "traffic.duckdb"
    shutil.copy(ui_scene.database, database)
    zones_dir = tmp_path / "zones"
    shutil.copytree(ui_scene.zones_dir, zones_dir)
    for example in (Path(__file__).resolve().parents[2] / "zones").glob("*.yaml"):
        shutil.copy(example, zones_dir / example.name)
    return database, zones_dir


@pytest.fixture()
def client(ui_dirs):
    database, zones_dir = ui_dirs
    app = create_app(UiConfig(database, zones_dir, None, "tester", token=TOKEN))
    return app.test_client()


@pytest.fixture()
def review_db(ui_dirs) -> Path:
    """The scene's database with three crossings made heavy (see :data:`HEAVY`) and a speed on every crossing."""
    database = ui_dirs[0]
    keys = sql(database, "SELECT video_id, track_id, line_id, frame FROM line_crossings ORDER BY ts, track_id")
    for index, cls in HEAVY.items():
        sql(database, "UPDATE line_crossings SET class = ? WHERE video_id = ? AND track_id = ? AND line_id = ? "
            "AND frame = ?", cls, *keys[index])  # fmt: skip
    sql(database, "UPDATE line_crossings SET speed_kmh = 30 + frame % 17")
    return database
