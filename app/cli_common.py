"""What every ``traffic-job`` command module shares: the error-to-exit-code wrapper and the text/JSON printer.

``app.cli`` and the command modules it registers (``app.cli_reid``) both import these, so no command module
imports ``app.cli`` (which imports them to register their groups).
"""

from __future__ import annotations

import functools
import json
import sys
from typing import Any, Callable

import click

from app.errors import TrafficJobError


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
