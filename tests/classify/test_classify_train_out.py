"""`classify train --out` is checked before anything is read or trained: a folder, or a path under a missing
folder without --create-dirs, is one line and exit 2 (as `report --out`), and no folder is made from a typo."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli import main
from app.store import labels as label_store


@pytest.fixture()
def empty_db(tmp_path: Path, monkeypatch) -> Path:
    database = tmp_path / "empty.duckdb"
    assert CliRunner().invoke(main, ["db", "upgrade", "--db", str(database)]).exit_code == 0

    def not_yet(*args, **kwargs):
        raise AssertionError("the labelled tracks were read before --out was checked")

    monkeypatch.setattr(label_store, "labelled_tracks", not_yet)
    return database


def _train(database: Path, out: Path, *extra: str):
    return CliRunner().invoke(main, ["classify", "train", "--db", str(database), "--out", str(out), *extra])


def _one_line_exit_2(result, *words: str) -> None:
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, (result.output, result.exception)
    assert all(w in lines[0] for w in words), lines[0]


def test_train_out_naming_an_existing_folder_is_refused_before_training(empty_db, tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    _one_line_exit_2(_train(empty_db, folder), "--out:", "is a folder")
    assert list(folder.iterdir()) == []  # no .partial left behind


def test_train_out_under_a_missing_folder_needs_create_dirs(empty_db, tmp_path):
    out = tmp_path / "missing" / "dir" / "types.pt"
    _one_line_exit_2(_train(empty_db, out), "--out: folder", "does not exist", "--create-dirs")
    assert not (tmp_path / "missing").exists()
    made = _train(empty_db, out, "--create-dirs")
    assert "labelled tracks were read" in str(made.exception)  # past the check: on to reading the labels
    assert out.parent.is_dir()


def test_a_checkpoint_save_that_fails_leaves_no_partial_file(tmp_path):
    from app.common.checkpoint_io import save_plain_checkpoint

    target = tmp_path / "types.pt"
    target.mkdir()  # the rename onto it fails
    with pytest.raises(OSError):
        save_plain_checkpoint({"format": "x"}, target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["types.pt"]
