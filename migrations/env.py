"""Alembic environment of traffic-job: runs the versions on the connection the application hands over.

The application (``app.store.migrate``) opens the DuckDB file itself, with its lock handling, and passes the open
connection in ``config.attributes["connection"]``. Offline mode (``--sql``) renders the DDL as DuckDB SQL.
"""

from __future__ import annotations

from alembic import context

from app.store.migrate import register_duckdb
from app.store.schema import metadata

register_duckdb()  # Alembic's DDL implementation for the "duckdb" dialect

config = context.config


def run_offline() -> None:
    """Emit the migration SQL without a database (``alembic upgrade head --sql``)."""
    context.configure(
        dialect_name="duckdb",
        target_metadata=metadata,
        literal_binds=True,
        transactional_ddl=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    """Run the migrations on the connection the application opened."""
    connection = config.attributes.get("connection")
    if connection is None:
        raise RuntimeError("traffic-job migrations run through the application: `traffic-job db upgrade --db FILE`")
    context.configure(connection=connection, target_metadata=metadata, transactional_ddl=True)
    with context.begin_transaction():
        context.run_migrations()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
