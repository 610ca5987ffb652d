"""Fixtures of the scale-out tests: a folder of tiny clips, and the database of a serial run over it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reliability"))

from rel_support import Archive, make_archive  # noqa: E402


@pytest.fixture(scope="session")
def scale_archive(tmp_path_factory) -> Archive:
    """Four 3-second clips of two cameras, with detections and camera files."""
    return make_archive(tmp_path_factory.mktemp("scale_archive"), {"cam1": 2, "cam2": 2}, seed=20)
