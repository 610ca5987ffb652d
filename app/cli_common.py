"""What every ``traffic-job`` command module shares: the error-to-exit-code wrapper, the text/JSON printer, and the
options that are job settings.

An option that is a job setting is declared with :func:`setting` and the job-file key it sets
(``@setting("video.sample_fps", "--sample-fps", type=SAMPLE_RATE)``); the command then builds its configuration
with :func:`job_config`, which hands the typed values to :func:`app.config.load_job` with the ``--job`` file, so
an option and a job-file key are one setting, checked by the same rules.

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
from typing import TYPE_CHECKING, Any

import click
from click.core import ParameterSource

from app.errors import ConfigError, TrafficJobError

if TYPE_CHECKING:
    from app.config import JobConfig

_SETTINGS = "traffic_job.settings"
"""Key in ``click.Context.meta`` of the settings the options of the running command hold: (given, defaults)."""
_GIVEN = (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT, ParameterSource.PROMPT)


def reports_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a TrafficJobError into one line on stderr and its exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except TrafficJobError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt as exc:  # a command that stops part-way says in its message what it left
            click.echo(f"interrupted: {exc}" if str(exc) else "interrupted", err=True)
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
        why = "read-only file system" if on_read_only_file_system(parent) else "permission denied"
        raise ConfigError(f"{option}: {path} cannot be written ({why})")


def on_read_only_file_system(folder: Path) -> bool:
    """Whether ``folder`` lies on a file system mounted read-only, where no user, root included, may write."""
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


class SampleRate(click.ParamType):
    """``--sample-fps``: frames per second, or ``native`` (None: every frame), the job file's ``video.sample_fps``."""

    name = "text"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float | None:
        if value is None or isinstance(value, float):
            return value
        if value == "native":
            return None
        try:
            fps = float(value)
        except ValueError:
            self.fail(f"{value!r} is not a number or 'native'", param, ctx)
        if fps <= 0:
            self.fail(f"{value!r} must be > 0", param, ctx)
        return fps


SAMPLE_RATE = SampleRate()

TRACKER_PRESETS = ("counting", "moving", "paper")
"""``--preset``'s choices: :data:`app.config.TRACKER_PRESETS`, spelt out so that ``--help`` does not import the
configuration (a test holds the two equal)."""


def setting(key: str, *param_decls: str, **attrs: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A click option that sets the job setting ``key`` (``"section.name"`` as a job file spells it, e.g.
    ``"tracker.min_conf"``) to its typed value. Given on the command line, it wins over the ``--job`` file; its
    default (when not None) is the command's own, below the job file's. The command receives the value only with
    ``expose_value=True``: it reads its settings from :func:`job_config`."""
    section, name = key.split(".")

    def remember(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        given = ctx.get_parameter_source(param.name or "") in _GIVEN
        if given or value not in (None, ()):  # () is a repeatable option not given
            layers = ctx.meta.setdefault(_SETTINGS, ({}, {}))
            layers[0 if given else 1].setdefault(section, {})[name] = value
        return value

    return click.option(*param_decls, callback=remember, **{"expose_value": False, **attrs})


def job_config(job_file: Path | None, tracks: bool = False) -> JobConfig:
    """The running command's configuration: its defaults, then ``job_file``, then the options given (see
    :func:`setting`). ``tracks``: the command runs the tracker, so it notes tracker settings that have no effect
    (:func:`app.config.ineffective_settings`); the other commands, which never track, do not."""
    from app.config import ineffective_settings, load_job

    given, defaults = click.get_current_context().meta.get(_SETTINGS, ({}, {}))
    config = load_job(job_file, given, defaults)
    for note in ineffective_settings(config) if tracks else ():
        click.echo(f"note: {note}", err=True)
    return config
