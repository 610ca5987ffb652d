"""Alembic, configured from code: where the migrations live, and upgrade/downgrade/revision on a connection.

The schema changes only through the versions in the repository's ``migrations/`` folder (SPEC section 2). There is
no ``alembic.ini``: :func:`alembic_config` builds the configuration and hands Alembic the caller's open connection
(``config.attributes["connection"]``), so a migration runs inside the caller's transaction and under the same
file lock as everything else :class:`app.store.database.Database` does.

A new revision is written with Alembic's API on the same configuration::

    from alembic import command
    from app.store.migrate import alembic_config
    command.revision(alembic_config(), message="add x", rev_id="0002")
"""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.ddl.impl import DefaultImpl
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy.engine import Connection

import app
from app.errors import DatabaseError


class DuckDBImpl(DefaultImpl):
    """Alembic's DDL implementation for duckdb-engine's dialect, which Alembic does not know by name.

    Defining the class registers it for ``__dialect__``. DuckDB runs DDL inside transactions, so a migration
    either applies completely or not at all.
    """

    __dialect__ = "duckdb"
    transactional_ddl = True


def migrations_dir() -> Path:
    """The folder holding ``env.py`` and ``versions/``.

    Looked up, in order, at ``app/_migrations`` (where a built wheel ships it, see the README's packaging note)
    and at ``<repo root>/migrations`` beside the ``app`` package (a source checkout or an editable install).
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
    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.set_main_option("path_separator", "os")
    if connection is not None:
        config.attributes["connection"] = connection
    return config


def head_revision() -> str:
    """The newest revision this version of traffic-job knows."""
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    if head is None:
        raise DatabaseError(f"no migration found in {migrations_dir()}")
    return head


def known_revisions() -> set[str]:
    """Every revision id in the migrations folder."""
    return {script.revision for script in ScriptDirectory.from_config(alembic_config()).walk_revisions()}


def current_revision(connection: Connection) -> str | None:
    """The revision the database is at, or None when it has never been migrated."""
    return MigrationContext.configure(connection).get_current_revision()


def upgrade(connection: Connection, revision: str = "head") -> None:
    """Migrate up to ``revision`` inside the connection's current transaction."""
    command.upgrade(alembic_config(connection), revision)


def downgrade(connection: Connection, revision: str) -> None:
    """Migrate down to ``revision`` (``"base"`` drops everything) inside the connection's current transaction."""
    command.downgrade(alembic_config(connection), revision)
