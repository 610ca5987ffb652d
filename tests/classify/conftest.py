"""A processed synthetic scene (vans stored as cars, as a COCO detector leaves them), every track labelled with its
true class, and a classifier trained on those labels by `classify train`."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli import main
from app.store import labels as label_store
from app.store.database import Database
from tests.classify.scene_db import SceneDatabase, scene_database


@dataclass(frozen=True)
class Trained:
    scene: SceneDatabase
    model: Path
    train_output: str


def label_truth(scene: SceneDatabase, labelled_by: str = "test") -> int:
    """Store every matched track's true class as its label; returns how many."""
    db = Database(scene.database)
    with db.transaction() as connection:
        for video_id, tracks in scene.truth.items():
            for track_id, name in tracks.items():
                assert label_store.set_label(connection, video_id, track_id, name, labelled_by, datetime(2024, 1, 2))
    return sum(len(t) for t in scene.truth.values())


@pytest.fixture(scope="session")
def classify_scene(tmp_path_factory) -> SceneDatabase:
    return scene_database(tmp_path_factory.mktemp("classify_scene"), duration_s=24.0, seed=5)


@pytest.fixture(scope="session")
def trained(classify_scene: SceneDatabase, tmp_path_factory) -> Trained:
    label_truth(classify_scene)
    model = tmp_path_factory.mktemp("classifier") / "types.pt"
    args = ["classify", "train", "--db", str(classify_scene.database), "--out", str(model), "--epochs", "10",
            "--min-tracks", "3"]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return Trained(classify_scene, model, result.output)


@pytest.fixture()
def scene_copy(trained: Trained, tmp_path: Path) -> SceneDatabase:
    """The labelled scene with its own copy of the database (tests that change stored rows)."""
    database = tmp_path / "traffic.duckdb"
    classify_scene = trained.scene
    shutil.copy(classify_scene.database, database)
    return SceneDatabase(database, classify_scene.zones_dir, classify_scene.video, classify_scene.detections_dir,
                         classify_scene.truth)  # fmt: skip
