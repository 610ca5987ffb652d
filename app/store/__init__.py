"""Storage stage: tracks and events into one DuckDB file (SPEC section 5).

The schema lives in ``migrations/`` (Alembic); ``schema`` mirrors it as SQLAlchemy Core tables for queries;
``database.Database`` is the entry point: short transactions, lock waiting, migrations, and one transaction per
video. All SQL of traffic-job lives in this package.
"""

from app.store.database import Database

__all__ = ["Database"]
