"""The wheel ships every sub-package of app/ and the migrations (pyproject lists packages explicitly)."""

from __future__ import annotations

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_app_package_is_listed_in_pyproject():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {".".join(init.parent.relative_to(REPO).parts) for init in (REPO / "app").rglob("__init__.py")}
    assert on_disk <= listed, f"add to pyproject's [tool.setuptools] packages: {sorted(on_disk - listed)}"
    assert {"app._migrations", "app._migrations.versions"} <= listed
