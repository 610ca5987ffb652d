"""Alembic, configured from code: where the migrations live, and upgrade/downgrade/revision on a connection.

The schema changes only through the versions in the repository's ``migrations/`` folder (SPEC section 2). There is
no ``alembic.ini``: :func:`alembic_config` builds the configuration and hands Alembic the caller's open connection
(``config.attributes["connection"]``), so a migration runs inside the caller's transaction and under the same
file lock as everything else :class:`app.store.database.Database` does. The revision graph and a database's
revision are read without Alembic (:func:`head_revision`, :func:`current_revision`), so a run whose database is
at head never imports it.

A new revision is written with Alembic's API on the same configuration::

    from alembic import command
    from app.store.migrate import alembic_config
    command.revision(alembic_config(), message="add x", rev_id="0002")
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import sqlalchemy as sa
from sqlalchemy.engine import Connection

import app
from app.errors import DatabaseError

if TYPE_CHECKING:  # Alembic (half a second to import) only where a migration runs: a run at head needs none
    from alembic.config import Config

_REVISION = re.compile(r"^(down_revision|revision)\s*(?::[^=]*)?=\s*(.*)$", re.MULTILINE)
_QUOTED = re.compile(r"[\"']([^\"']+)[\"']")


@cache
def register_duckdb() -> None:
    """Give Alembic a DDL implementation for duckdb-engine's dialect, which it does not know by name (defining
    the class registers it for ``__dialect__``). DuckDB runs DDL inside transactions, so a migration either
    applies completely or not at all. Once per process, before Alembic runs."""
    from alembic.ddl.impl import DefaultImpl

    class DuckDBImpl(DefaultImpl):
        __dialect__ = "duckdb"
        transactional_ddl = True


def migrations_dir() -> Path:
    """The folder holding ``env.py`` and ``versions/``.

    Looked up, in order, at ``app/_migrations`` (where a built wheel ships it: pyproject.toml's package-dir
    mapping) and at ``<repo root>/migrations`` beside the ``app`` package (a source checkout or an editable install).
    """
    package = Path(app.__file__).resolve().parent
    candidates = (package / "_migrations", package.parent / "migrations")
    for folder in candidates:
        if (folder / "env.py").is_file() and (folder / "versions").is_dir():
            return folder
    raise DatabaseError(
        "the database migrations are missing from this installation (looked in "
        + " and ".join(str(c) for c in candidates)
        + "); reinstall traffic-job"
    )


def alembic_config(connection: Connection | None = None) -> Config:
    """An Alembic configuration for this project's migrations, bound to ``connection`` when given."""
    from alembic.config import Config

    register_duckdb()
    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.set_main_option("path_separator", "os")
    if connection is not None:
        config.attributes["connection"] = connection
    return config


def _revision_graph() -> dict[str, tuple[str, ...]]:
    """Each revision of the migrations folder with the revisions it revises, read from the version files'
    ``revision`` and ``down_revision`` lines (as Alembic's ``ScriptDirectory`` finds them, without importing it)."""
    graph = {}
    for path in sorted((migrations_dir() / "versions").glob("*.py")):
        fields = {name: _QUOTED.findall(value) for name, value in _REVISION.findall(path.read_text())}
        if fields.get("revision"):
            graph[fields["revision"][0]] = tuple(fields.get("down_revision", ()))
    return graph


def head_revision() -> str:
    """The newest revision this version of traffic-job knows."""
    graph = _revision_graph()
    heads = set(graph) - {down for downs in graph.values() for down in downs}
    if len(heads) != 1:
        raise DatabaseError(f"{len(heads)} newest revisions in {migrations_dir()} ({', '.join(sorted(heads))}): "
                            "expected one")  # fmt: skip
    return heads.pop()


def known_revisions() -> set[str]:
    """Every revision id in the migrations folder."""
    return set(_revision_graph())


def current_revision(connection: Connection) -> str | None:
    """The revision the database is at (Alembic's ``alembic_version`` table), or None when it was never migrated."""
    tables = sa.text("SELECT count(*) FROM information_schema.tables WHERE table_name = 'alembic_version'")
    if not connection.execute(tables).scalar():
        return None
    versions = connection.execute(sa.text("SELECT version_num FROM alembic_version")).scalars().all()
    if len(versions) > 1:
        raise DatabaseError(f"the database is at {len(versions)} revisions at once ({', '.join(versions)})")
    return versions[0] if versions else None


def upgrade(connection: Connection, revision: str = "head") -> None:
    """Migrate up to ``revision`` inside the connection's current transaction."""
    from alembic import command

    command.upgrade(alembic_config(connection), revision)


def downgrade(connection: Connection, revision: str) -> None:
    """Migrate down to ``revision`` (``"base"`` drops everything) inside the connection's current transaction."""
    from alembic import command

    command.downgrade(alembic_config(connection), revision)
