"""The import graph of app/: no circles, and data flows one way (SPEC section 2).

Read from the source with ``ast`` (nothing is imported), so an import inside a function, or one hidden under
``TYPE_CHECKING``, counts as much as one at the top of a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

APP = Path(__file__).resolve().parents[1] / "app"

STAGES = (
    "video",
    "detect",
    "track",
    "reid",
    "classify",
    "store",
    "analytics",
    "camera_file",
    "report",
    "audit",
    "evaluate",
    "train",
)
"""Stage packages in the order data flows (SPEC section 2); each imports only from those before it and from
:data:`SHARED`. ``classify`` sits before ``store``: it takes its rows from the caller, as the stages before the store
do, and the store keeps plain rows, so it imports neither ``classify`` nor ``analytics``."""

WIRING = ("job", "ui")
"""What wires the stages together, with the command line (app.cli, every app.cli_* and app.__main__): these may
import any stage; no stage imports them."""

SHARED = ("common",)
"""Small shared pieces (with the top-level app, app.config, app.values and app.errors): any package imports them;
they import no stage and nothing that wires the stages."""


def _modules() -> dict[str, Path]:
    modules = {}
    for path in APP.rglob("*.py"):
        parts = ("app", *path.relative_to(APP).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _imports(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The app modules ``module`` imports (``from pkg import name`` counts as ``pkg.name`` when that is a module)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {module: _imports(module, path, modules) for module, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each a circle of imports."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def _top(module: str) -> str:
    """The package (or top-level module) of app/ that ``module`` is in: ``app.store.labels`` -> ``store``."""
    return module.split(".")[1] if "." in module else module


def _above_the_stages(module: str) -> bool:
    top = _top(module)
    return top in WIRING or top in ("cli", "__main__") or top.startswith("cli_")


def _stage(module: str) -> str | None:
    top = _top(module)
    return top if "." in module and top in STAGES else None


def _packages() -> set[str]:
    """Every package of app/ (a folder of Python files, with or without ``__init__.py``), by name."""
    return {path.relative_to(APP).parts[0] for path in APP.glob("*/**/*.py")}


def _unplaced(packages: set[str]) -> list[str]:
    return sorted(packages - set(STAGES) - set(WIRING) - set(SHARED))


def _against_the_flow(graph: dict[str, set[str]]) -> list[str]:
    return sorted(
        f"{module} -> {target}"
        for module, targets in graph.items()
        if (stage := _stage(module))
        for target in targets
        if (after := _stage(target)) and STAGES.index(after) > STAGES.index(stage)
    )


def test_the_walker_sees_lazy_and_relative_imports(tmp_path):
    (tmp_path / "pkg").mkdir()
    source = "from . import b\n\ndef f():\n    from app.pkg.c import thing\n"
    (tmp_path / "pkg" / "a.py").write_text(source)
    modules = {
        "app.pkg.a": tmp_path / "pkg" / "a.py",
        "app.pkg.b": tmp_path,
        "app.pkg.c": tmp_path,
        "app.pkg": tmp_path,
    }
    assert _imports("app.pkg.a", tmp_path / "pkg" / "a.py", modules) == {"app.pkg.b", "app.pkg.c"}
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    assert _cycles(_graph()) == []


def test_no_stage_imports_the_job_or_the_command_line():
    upward = sorted(
        f"{module} -> {target}"
        for module, targets in _graph().items()
        if not _above_the_stages(module)
        for target in targets
        if _above_the_stages(target)
    )
    assert upward == []


def test_stages_import_only_stages_before_them():
    assert _against_the_flow(_graph()) == []


def test_an_arrow_against_the_flow_is_seen():
    graph = {"app.classify.labelled": {"app.store.labels"}, "app.store.arrow_tables": {"app.analytics.events"}}
    assert _against_the_flow(graph) == [
        "app.classify.labelled -> app.store.labels",
        "app.store.arrow_tables -> app.analytics.events",
    ]
    assert _against_the_flow({"app.analytics.events": {"app.store.schema", "app.common.columns"}}) == []


def test_every_package_has_its_place():
    assert _unplaced(_packages()) == []
    assert _unplaced({"video", "job", "common", "newstage"}) == ["newstage"]


def test_the_shared_pieces_import_no_stage_and_no_wiring():
    reaching = sorted(
        f"{module} -> {target}"
        for module, targets in _graph().items()
        if module in ("app", "app.config", "app.values", "app.errors") or _top(module) in SHARED
        for target in targets
        if _stage(target) or _above_the_stages(target)
    )
    assert reaching == []


def test_app_top_level_holds_only_the_cli_config_shared_values_and_errors():
    loose = {p.stem for p in APP.glob("*.py") if p.stem != "cli" and not p.stem.startswith("cli_")}
    assert loose == {"__init__", "__main__", "config", "errors", "values"}


def test_config_is_a_leaf():
    assert _graph()["app.config"] <= {"app.errors"}
