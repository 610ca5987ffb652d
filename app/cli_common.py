"""What every ``traffic-job`` command module shares: the error-to-exit-code wrapper and the text/JSON printer.

``app.cli`` and the command modules it registers (``app.cli_reid``) both import these, so no command module
imports ``app.cli`` (which imports them to register their groups).
"""

from __future__ import annotations

import functools
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from app.errors import ConfigError, TrafficJobError


def reports_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a TrafficJobError into one line on stderr and its exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except TrafficJobError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)

    return wrapper


def emit(as_json: bool, payload: Any, text: str) -> None:
    """Print ``payload`` as indented JSON with ``--json``, else the human-readable ``text``."""
    click.echo(json.dumps(payload, indent=2, default=str) if as_json else text)


def check_output_file(path: Path, option: str, create_dirs: bool = False) -> None:
    """Refuse (ConfigError naming ``option``) an output file that is a folder, cannot be written, or whose folder
    does not exist: a typo in a path would otherwise create folders. ``create_dirs`` creates a missing folder."""
    if path.is_dir():
        raise ConfigError(f"{option}: {path} is a folder, expected a file path")
    parent = path.parent
    if not parent.exists():
        if not create_dirs:
            raise ConfigError(f"{option}: folder {parent} does not exist (check the path, or give --create-dirs)")
        parent.mkdir(parents=True, exist_ok=True)
    if not parent.is_dir():
        raise ConfigError(f"{option}: {parent} is not a folder")
    if path.exists() and not os.access(path, os.W_OK) or not path.exists() and not os.access(parent, os.W_OK):
        raise ConfigError(f"{option}: {path} cannot be written (permission denied)")
