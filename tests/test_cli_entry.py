"""The console script's entry (``app.cli.run``, also ``python -m app``): main's exit codes, then a frozen heap."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from app import cli

ROOT = Path(__file__).resolve().parents[1]


def test_the_console_script_is_run() -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["traffic-job"] == "app.cli:run"


@pytest.mark.parametrize(("argv", "code"), [(["--version"], 0), (["process", "--no-such-option"], 2)])
def test_run_keeps_main_exit_code_and_freezes_the_heap_after_it(
    monkeypatch: pytest.MonkeyPatch, argv: list[str], code: int
) -> None:
    events: list[str] = []
    real_main = cli.main.main

    def main(*args: Any, **kwargs: Any) -> Any:
        events.append("main")
        return real_main(*args, **kwargs)

    monkeypatch.setattr(cli.main, "main", main)
    monkeypatch.setattr(cli.gc, "freeze", lambda: events.append("freeze"))
    monkeypatch.setattr(sys, "argv", ["traffic-job", *argv])
    with pytest.raises(SystemExit) as exited:
        cli.run()
    assert exited.value.code == code
    assert events == ["main", "freeze"]


def test_python_dash_m_app_is_the_same_command(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "app", "process", str(tmp_path / "none"), "--db", str(tmp_path / "t.duckdb")],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "t.duckdb").exists()
