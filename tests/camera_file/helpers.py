"""The example camera file, and writing a camera file for a test."""

from __future__ import annotations

from pathlib import Path

import yaml

EXAMPLE = Path(__file__).resolve().parents[2] / "zones" / "example_c010.yaml"


def write(tmp_path: Path, data, name: str = "c010.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path
