"""Schema revisions (alembic's, kept in the table ``delibctl_schema_version``) and the upgrade.

A fresh database is built by running the migrations (``upgrade head``; a fresh SQLite file gets
their recorded result instead, store/fresh_sqlite.py); an older one is
refused until :func:`upgrade` (``delibctl db upgrade``) has brought it forward, after a backup;
a newer one is refused outright.
"""

from __future__ import annotations

import glob
import os
import sqlite3
from datetime import UTC, datetime
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import Connection
from sqlalchemy import exc as sa_exc

from delibctl import testhooks
from delibctl.store.engine import (
    BUSY_TIMEOUT_MS,
    VERSION_TABLE,
    WRITE,
    check_sqlite_file,
    lock_schema,
    make_engine,
    refuse_no_file,
    sqlite_path,
    where_of,
)
from delibctl.store.errors import StoreError, translate_error

if TYPE_CHECKING:
    from alembic.config import Config as AlembicConfig
    from alembic.script import ScriptDirectory


def _migrations_dir() -> Path:
    """Where the revisions are: inside the installed package, or (a source checkout run in
    place, where setuptools' package-dir mapping has not happened) the top-level migrations/."""
    try:
        return Path(str(files("delibctl.migrations")))
    except ModuleNotFoundError:
        source = Path(__file__).resolve().parents[2] / "migrations"
        if (source / "env.py").is_file():
            return source
        raise StoreError("delibctl is installed without its migrations (reinstall it)") from None


# The newest revision in migrations/versions. Opening a store at head reads its version row
# and compares it with this, so ordinary commands never import alembic (half a second of
# start-up); alembic is loaded only to create, upgrade or explain a store not at head.
# tests/test_store.py keeps it equal to alembic's own head.
HEAD_REVISION = "0011"


def alembic_config() -> AlembicConfig:
    from alembic.config import Config as AlembicConfig

    cfg = AlembicConfig()
    cfg.set_main_option("script_location", str(_migrations_dir()).replace("%", "%%"))
    return cfg


def alembic_scripts() -> ScriptDirectory:
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config())


def head_revision() -> str:
    return HEAD_REVISION


def is_known_revision(revision: str) -> bool:
    from alembic.util.exc import CommandError

    try:
        return alembic_scripts().get_revision(revision) is not None
    except CommandError:
        return False


def migrate(conn: Connection, target: str) -> None:
    from alembic import command

    cfg = alembic_config()
    cfg.attributes["connection"] = conn
    command.upgrade(cfg, target)


def current_revision(conn: Connection) -> str | None:
    """The revision recorded in the version table (alembic keeps one row per head; ours is linear)."""
    rows = [r[0] for r in conn.exec_driver_sql(f"SELECT version_num FROM {VERSION_TABLE}")]
    if len(rows) > 1:
        raise StoreError(f"schema revisions {', '.join(sorted(rows))} are all recorded as current: not a delibctl database")
    return rows[0] if rows else None


def table_names(conn: Connection) -> set[str]:
    if conn.dialect.name == "sqlite":
        rows = conn.exec_driver_sql("SELECT name FROM sqlite_master WHERE type = 'table'")
        return {r[0] for r in rows if not r[0].startswith("sqlite_")}
    from sqlalchemy import inspect

    return set(inspect(conn).get_table_names())



def schema_problem(where: str, tables: set[str], current: str | None, head: str) -> StoreError:
    """Why a database that is not at ``head`` cannot be used as it is."""
    if VERSION_TABLE not in tables:
        if tables:
            return StoreError(f"{where} is not a delibctl database (no {VERSION_TABLE} table)")
        return StoreError(
            f"no delibctl data in {where} (empty database; run a command that writes, e.g. `delibctl train`, first)"
        )
    if current is None:
        return StoreError(f"{where} is not a delibctl database (no schema revision recorded)")
    if is_known_revision(current):
        return StoreError(
            f"database is at schema revision {current}, this delibctl needs {head}: run `delibctl db upgrade`"
        )
    return StoreError(
        f"database schema revision {current} is newer than this delibctl knows (head {head}): upgrade delibctl"
    )



# --------------------------------------------------------------------------- upgrade


def upgrade(url: str) -> Path | None:
    """Bring the database to this delibctl's schema head; return the backup made first.

    A SQLite file is first copied with the sqlite3 backup API to
    ``<file>.bak-<revision>-<UTC timestamp>`` (taken while holding the write lock, so the copy is
    exactly what was migrated). Returns None when there was nothing to do (already at head) or
    nothing to copy: a PostgreSQL database gets no file backup (back it up with the server's
    tools, e.g. pg_dump); its upgrade is instead one transaction, as alembic's PostgreSQL DDL
    is transactional, so an upgrade that fails or is interrupted leaves it as it was. Downgrades are not supported: a database newer than this
    delibctl is refused, and going back means restoring a backup.
    """
    path = sqlite_path(url)
    where = where_of(url, path)
    if path is not None:
        refuse_no_file(path, "nothing to upgrade")
        check_sqlite_file(path)
    head = head_revision()
    engine = make_engine(url, BUSY_TIMEOUT_MS)
    try:
        with engine.connect() as conn:
            conn.execution_options(**{WRITE: True})
            with conn.begin():
                lock_schema(conn)  # two upgrades of one server database: the second waits, then finds head
                tables = table_names(conn)
                current = current_revision(conn) if VERSION_TABLE in tables else None
                if current == head:
                    return None
                if current is None or not is_known_revision(current):
                    raise schema_problem(where, tables, current, head)
                backup = _backup(path, current, BUSY_TIMEOUT_MS) if path is not None else None
                _test_hold("backup")
                migrate(conn, "head")
                _test_hold("migrated")
            return backup
    except sa_exc.DBAPIError as exc:
        raise translate_error(exc, where) from None
    finally:
        engine.dispose()


# The fault suite's hold of `db upgrade` at "backup" or "migrated" is delibctl.testhooks'; its
# name stays importable from here, where the tests find it.
HOLD_UPGRADE_ENV = testhooks.HOLD_UPGRADE_ENV


def _test_hold(point: str) -> None:
    if testhooks.hold_upgrade() != point:
        return
    testhooks.hold(f"held at {point} ({HOLD_UPGRADE_ENV})")
    raise StoreError(f"{HOLD_UPGRADE_ENV}: held 600 s and was not signalled")


def stored_revision(url: str) -> str | None:
    """The schema revision the database records, read as it is (None: no database, or none recorded)."""
    path = sqlite_path(url)
    if path is not None and not path.is_file():
        return None
    engine = make_engine(url, BUSY_TIMEOUT_MS)
    try:
        with engine.connect() as conn:
            return current_revision(conn) if VERSION_TABLE in table_names(conn) else None
    except sa_exc.DBAPIError as exc:
        raise translate_error(exc, where_of(url, path)) from None
    finally:
        engine.dispose()


def _backup(path: Path, revision: str, busy_timeout_ms: int) -> Path:
    """Copy the database with the sqlite3 backup API (a consistent copy, WAL content included).

    Called while the caller holds the write lock, so nobody can commit in between and the copy
    is exactly the database then migrated. It reads through a connection of its own: a WAL
    reader is not blocked by the writer, whereas backing up through the connection that holds
    the write transaction was seen to wait forever.
    """
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    target = Path(f"{path}.bak-{revision}-{stamp}")
    n = 1
    while target.exists():  # two upgrades within a second: never overwrite a backup
        target = Path(f"{path}.bak-{revision}-{stamp}-{n}")
        n += 1
    # Written under a temporary name and renamed once complete and on disk, so a backup that
    # exists is whole: a kill mid-copy leaves only a ``.partial`` file, removed by the next
    # upgrade (which holds the write lock, so no other upgrade is writing one).
    for stale in path.parent.glob(glob.escape(path.name) + ".bak-*.partial*"):  # and its -journal
        stale.unlink(missing_ok=True)
    partial = Path(f"{target}.partial")
    try:
        source = sqlite3.connect(path, timeout=busy_timeout_ms / 1000)
        try:
            dest = sqlite3.connect(partial)
            try:
                source.backup(dest)
            finally:
                dest.close()
        finally:
            source.close()
        with partial.open("rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(partial, target)
    except (sqlite3.Error, OSError) as exc:
        partial.unlink(missing_ok=True)
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise StoreError(f"cannot back up {path} to {target} ({reason}); nothing was upgraded") from None
    return target

