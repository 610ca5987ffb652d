"""``analytics`` is pure (SPEC 2, issue 26): it imports no YAML library, not even through another app module, and
opens no file; camera files are read by :mod:`app.camera_file`, which hands it a ready ``CameraZones``.

Read from the source with ``ast`` (nothing is imported), like ``tests/test_imports.py``: an import inside a
function or under ``TYPE_CHECKING`` counts.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

APP = Path(__file__).resolve().parents[2] / "app"
YAML_LIBRARIES = ("yaml", "ruamel")
FILE_READS = {"read_text", "read_bytes", "write_text", "write_bytes", "open"}
"""Method names that open a file (``Path.read_text``, ``Path.open``, ...); ``open(...)`` itself is checked too."""


def _module_path(module: str) -> Path | None:
    """The source of app module ``module`` (``app.a.b``), None when it is no module of app/."""
    parts = module.split(".")[1:]
    for path in (APP.joinpath(*parts).with_suffix(".py"), APP.joinpath(*parts, "__init__.py")):
        if parts and path.is_file():
            return path
    return APP / "__init__.py" if not parts else None


def _imports(path: Path) -> list[str]:
    """Every module name ``path`` imports, absolute (``from .x import y`` gives ``pkg.x`` and ``pkg.x.y``)."""
    package = ".".join(("app", *path.relative_to(APP).parent.parts))
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            names += [base, *(f"{base}.{alias.name}" for alias in node.names)]
    return names


def _reached_from(start: list[Path]) -> dict[Path, list[str]]:
    """The app modules ``start`` imports, directly or through each other, each with what it imports."""
    seen: dict[Path, list[str]] = {}
    todo = list(start)
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen[path] = _imports(path)
        todo += [p for name in seen[path] if name.startswith("app") for p in [_module_path(name)] if p is not None]
    return seen


def _yaml_imports(modules: dict[Path, list[str]]) -> list[str]:
    return sorted(
        f"{path.relative_to(APP.parent)} imports {name}"
        for path, names in modules.items()
        for name in names
        if name.split(".")[0] in YAML_LIBRARIES
    )


def _file_opens(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None
        if name == "open" or (isinstance(func, ast.Attribute) and name in FILE_READS):
            found.append(f"{path.relative_to(APP.parent)}:{node.lineno} calls {name}()")
    return found


ANALYTICS = sorted((APP / "analytics").rglob("*.py"))


def test_the_checks_see_a_yaml_import_behind_an_app_module_and_a_file_opened(tmp_path, monkeypatch):
    (tmp_path / "analytics").mkdir()
    (tmp_path / "common").mkdir()
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "analytics" / "zones.py").write_text(
        "from app.common.reader import load\n\ndef read(p):\n    with open(p) as f:\n        return p.read_text()\n"
    )
    (tmp_path / "common" / "reader.py").write_text("def load(text):\n    from ruamel.yaml import YAML\n")
    monkeypatch.setattr(sys.modules[__name__], "APP", tmp_path)
    zones = tmp_path / "analytics" / "zones.py"
    assert _yaml_imports(_reached_from([zones])) == [
        f"{tmp_path.name}/common/reader.py imports ruamel.yaml",
        f"{tmp_path.name}/common/reader.py imports ruamel.yaml.YAML",
    ]
    assert _file_opens(zones) == [
        f"{tmp_path.name}/analytics/zones.py:4 calls open()",
        f"{tmp_path.name}/analytics/zones.py:5 calls read_text()",
    ]


def test_analytics_imports_no_yaml_library_even_indirectly():
    assert ANALYTICS
    assert _yaml_imports(_reached_from(ANALYTICS)) == []


def test_analytics_opens_no_file():
    assert [found for path in ANALYTICS for found in _file_opens(path)] == []
