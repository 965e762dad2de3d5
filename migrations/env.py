"""Alembic environment for delibctl's schema (run programmatically by delibctl.store.versions).

The Store hands over an open connection in ``config.attributes["connection"]`` so the migration
runs inside the Store's own transaction (BEGIN IMMEDIATE on SQLite, all or nothing). Without one
(e.g. a developer running ``alembic`` by hand) it connects to ``sqlalchemy.url``.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection, create_engine

# The version table's name is the store's (engine.VERSION_TABLE): a store reads the revision
# from the table the migrations write, so the name is defined once, there.
from delibctl.store.engine import VERSION_TABLE
from delibctl.store.models import metadata


def _run(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=metadata,
        version_table=VERSION_TABLE,
        # SQLite cannot ALTER most things in place; batch mode copies the table when needed.
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    given = context.config.attributes.get("connection")
    if given is not None:
        _run(given)
        return
    url = context.config.get_main_option("sqlalchemy.url")
    if not url:
        raise RuntimeError("no connection given and no sqlalchemy.url set")
    engine = create_engine(url)
    try:
        with engine.begin() as connection:
            _run(connection)
    finally:
        engine.dispose()


if context.is_offline_mode():
    raise RuntimeError("offline (--sql) migrations are not supported by delibctl")
run_migrations_online()
