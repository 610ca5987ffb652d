"""A processed synthetic scene (vans stored as cars) and the UI application over it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from app.ui.server import UiConfig, create_app
from tests.classify.scene_db import SceneDatabase, scene_database

TOKEN = "test-token"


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
