"""Bulk writes of samples: the bulk of every trial's rows, in each database's fastest way.

SQLite: the DBAPI's own ``executemany`` of plain tuples, past SQLAlchemy's per-row dict
handling. PostgreSQL: ``COPY samples FROM STDIN`` in binary format, two to three times faster
than psycopg's ``executemany`` (benchmarks/bench_store.py; docs/performance.md, "PostgreSQL
writes"). Binary COPY sends every float as its 8 IEEE bytes, so -0.0 and every finite double
arrive bit for bit, NULL stays NULL, and the rows get their ids in the order they are sent,
as the INSERTs gave them. Both run in the caller's transaction, on its connection.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import Connection
from sqlalchemy import exc as sa_exc

SAMPLE_COLUMNS = ("trial_id", "cycle", "problem_class", "process", "budget_ms", "error", "reward", "modelled_ms",
                  "wall_ms", "exploration", "acted", "propensity", "features_json")
# The columns' PostgreSQL types (models.Sample): binary COPY needs each value in its column's
# exact wire format (an int4 is 4 bytes), so psycopg is told them rather than guessing from
# the Python type.
_SAMPLE_PG_TYPES = ("int4", "int4", "int4", "varchar", "float8", "float8", "float8", "float8", "float8", "bool",
                    "bool", "float8", "text")
SAMPLE_COPY = f"COPY samples ({', '.join(SAMPLE_COLUMNS)}) FROM STDIN (FORMAT BINARY)"


def sample_insert(paramstyle: str) -> str:
    """The samples' INSERT in the driver's own parameter style (sqlite3: ?, psycopg: %s)."""
    mark = "?" if paramstyle == "qmark" else "%s"
    return (f"INSERT INTO samples ({', '.join(SAMPLE_COLUMNS)}) "
            f"VALUES ({', '.join(mark for _ in SAMPLE_COLUMNS)})")


def insert_samples(conn: Connection, rows: Sequence[tuple[Any, ...]]) -> None:
    """Insert ``rows`` (tuples in SAMPLE_COLUMNS' order) into samples, in order."""
    if conn.dialect.name == "postgresql":
        _copy_samples(conn, rows)
    else:
        conn.exec_driver_sql(sample_insert(conn.dialect.paramstyle), rows)


def _copy_samples(conn: Connection, rows: Sequence[tuple[Any, ...]]) -> None:
    dbapi = conn.dialect.loaded_dbapi
    raw = conn.connection  # the pooled psycopg connection of this transaction
    cursor = raw.cursor()
    try:
        with cursor.copy(SAMPLE_COPY) as copy:
            copy.set_types(_SAMPLE_PG_TYPES)
            for row in rows:
                copy.write_row(row)
    except dbapi.Error as exc:
        # Said as SQLAlchemy says an error of its own statements (the store turns that into
        # one line), and a lost connection is dropped from the pool as SQLAlchemy would.
        lost = conn.dialect.is_disconnect(exc, raw.dbapi_connection, cursor)
        if lost:
            conn.invalidate(exc)
        raise sa_exc.DBAPIError.instance(
            SAMPLE_COPY, None, exc, dbapi.Error, connection_invalidated=lost, dialect=conn.dialect
        ) from exc
    finally:
        cursor.close()
