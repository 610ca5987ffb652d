"""The example camera file as data, for a test to edit."""

from __future__ import annotations

import pytest
import yaml

from tests.camera_file.helpers import EXAMPLE


@pytest.fixture()
def example() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())
