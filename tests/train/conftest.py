"""Fixtures of the training tests: a tiny synthetic YOLO-txt dataset, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from app.train.synthetic import synthetic_dataset


@pytest.fixture(autouse=True, scope="session")
def _few_threads():
    """One intra-op thread: on the shared 2-core test machine a second one mostly spins waiting for the first."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """DATA.yaml of 2 train clips and 1 val clip, 2 s each at 320 x 180, every 5th frame (12 images)."""
    root = tmp_path_factory.mktemp("tiny_synthetic")
    return synthetic_dataset(
        root, n_clips=2, seed=7, val_clips=1, duration_s=2.0, frame_step=5, size=(320, 180), min_box_px=4.0
    )
