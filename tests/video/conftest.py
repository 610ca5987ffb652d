"""Clips for the video tests, rendered once per session by the synthetic scene generator."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.video.scene import SceneSpec
from app.video.synthetic import SceneFiles, render_scene

BUSY_SPEC = SceneSpec(
    duration_s=20.0,
    seed=7,
    arrivals_per_min=90.0,
    class_mix=(0.25, 0.25, 0.25, 0.25),
    turn_fraction=0.5,
    stop_fraction=0.5,
)
"""A short, busy clip: every class, turns into both side roads, bus-stop dwells and occlusions."""


@pytest.fixture(scope="session")
def busy_spec() -> SceneSpec:
    return BUSY_SPEC


@pytest.fixture(scope="session")
def busy_scene(tmp_path_factory: pytest.TempPathFactory) -> SceneFiles:
    return render_scene(BUSY_SPEC, tmp_path_factory.mktemp("busy_scene"))


@pytest.fixture(scope="session")
def short_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 6 s, 10 fps (60 frames) MJPG clip."""
    files = render_scene(SceneSpec(duration_s=6.0, seed=3), tmp_path_factory.mktemp("short_clip"))
    return files.video
