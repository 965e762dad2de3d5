"""URLs, file checks and engines: which database a URL names, and a connection set up for it.

On PostgreSQL a connection gives up connecting, and waiting for a lock, after the busy
timeout (libpq's ``connect_timeout``, the server's ``lock_timeout``), and plans without JIT
compilation, unless the URL says otherwise; the server's MVCC needs nothing else set.

On SQLite every connection runs in WAL mode (readers never wait for the writer), waits up to a
busy timeout for the lock, enforces foreign keys, and writes in ``BEGIN IMMEDIATE``
transactions: the write lock is taken up front, so two delibctl processes writing at once queue
instead of one failing half-way through with a lock upgrade error.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sqlite3
import weakref
from pathlib import Path
from typing import Any, cast

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url

from delibctl.store.errors import StoreError

ENV_VAR = "DELIBCTL_DB"
DEFAULT_URL = "sqlite:///./delibctl.db"
VERSION_TABLE = "delibctl_schema_version"  # alembic's version table (migrations/env.py imports it)
BUSY_TIMEOUT_MS = 10_000
WRITE = "delibctl_write"  # connection execution option: begin with BEGIN IMMEDIATE
# Each SQLite engine's connections checked out now that have begun a write since checkout, by
# id: what end_abandoned_writes looks through. (Weakly by engine: a closed store's engine takes
# its entry with it.)
_WRITERS: weakref.WeakKeyDictionary[Engine, dict[int, sqlite3.Connection]] = weakref.WeakKeyDictionary()
_SQLITE_MAGIC = b"SQLite format 3\x00"


class _QuietSecondaryError(logging.Filter):
    """Drops psycopg's warnings that it could not end a COPY, a pipeline (an ``executemany``) or
    a transaction whose block raised ("error ignored terminating ...", "... exiting ...", "... in
    rollback ..."): it logs them only while the block's own error (a lost connection, say) leaves
    it, and that error is what the store reports, as one line; a warning would be three more on
    stderr (Python's last-resort handler prints it when no logging is configured). Which of them
    psycopg logs depends on when it notices the loss (a pipeline whose server went away during
    its sync says "exiting"; tests/test_postgres.py saw both)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("error ignored ")


logging.getLogger("psycopg").addFilter(_QuietSecondaryError())


def resolve_url(db: str | None) -> str:
    """``db`` if given, else ``$DELIBCTL_DB``, else ``./delibctl.db``; a plain path is a SQLite file."""
    value = db if db else os.environ.get(ENV_VAR) or DEFAULT_URL
    if "://" in value:
        return value
    return "sqlite:///" + str(Path(value).expanduser())


def sqlite_path(url: str) -> Path | None:
    """The file of a SQLite URL (``file:`` URIs included); None for memory or another database."""
    try:
        u = make_url(url)
    except sa_exc.ArgumentError:
        raise StoreError(f"not a database URL or file path: {url!r}") from None
    if u.get_backend_name() != "sqlite":
        return None
    database = u.database or ""
    if u.query.get("uri") in ("true", "1") and database.startswith("file:"):
        # file://host/path: only the local form is meaningful
        database = database.removeprefix("file:").removeprefix("//")
    if database in ("", ":memory:") or "mode=memory" in url:
        return None
    return Path(database)


def check_sqlite_file(path: Path) -> None:
    """Refuse what SQLite would only notice later (or never): not SQLite at all, or cut short."""
    where = str(path)
    try:
        size = path.stat().st_size
        if size == 0:
            return  # an empty file is an empty SQLite database
        with path.open("rb") as f:
            header = f.read(100)
    except OSError as exc:
        raise StoreError(f"cannot read {where} ({exc.strerror or exc.__class__.__name__})") from None
    if len(header) < 100 or not header.startswith(_SQLITE_MAGIC):
        raise StoreError(f"{where} is not a delibctl database (not an SQLite file)")
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    counter_valid = header[24:28] == header[92:96]
    wal = Path(f"{path}-wal")
    wal_busy = wal.exists() and wal.stat().st_size > 0
    # With a live WAL the main file may legitimately lag; otherwise it holds every page whole.
    if not wal_busy and page_size and (size % page_size or (counter_valid and size < pages * page_size)):
        raise StoreError(f"{where} is not a delibctl database (truncated: {size} bytes)")


def refuse_no_file(path: Path, why: str, *, role: str = "", noun: str = "database") -> None:
    """Refuse a folder, or no file at all, where a store must already be: ``why`` says what
    could not be done without it ("no database at PATH (nothing to check)"); ``role`` and
    ``noun`` name the store as the command does ("source PATH is a directory, not a delibctl
    store")."""
    if path.is_dir():
        raise StoreError(f"{role}{path} is a directory, not a delibctl {noun}")
    if not path.exists():
        raise StoreError(f"no {noun} at {path} ({why})")


def where_of(url: str, path: Path | None) -> str:
    """How messages name a database: its file, else its URL with any password hidden."""
    return str(path) if path is not None else make_url(url).render_as_string(hide_password=True)



def _postgres_connect_args(u: Any, busy_timeout_ms: int, read_only: bool = False) -> dict[str, Any]:
    """libpq settings of a PostgreSQL connection, unless the URL sets them itself.

    A host that drops packets would otherwise leave a command hanging at connect for ever, and
    a lock held by a hung client would hold every writer of that set for ever; as on SQLite,
    waiting is bounded by the busy timeout, after which the command says the database is
    busy (or cannot be reached) in one line."""
    args: dict[str, Any] = {}
    if "connect_timeout" not in u.query:
        args["connect_timeout"] = max(1, busy_timeout_ms // 1000)
    if "options" not in u.query:
        # jit=off: delibctl's queries read a batch's rows through indexes; a plan costed over
        # a big store's averages switched JIT on and spent ~0.1 s compiling it (issue 15).
        args["options"] = f"-c lock_timeout={int(busy_timeout_ms)} -c jit=off"
    if read_only:
        # Every transaction of the session is read-only: the server refuses any write (delibctl ui).
        args["options"] = f"{args.get('options', u.query.get('options', ''))} -c default_transaction_read_only=on".strip()
    return args


def _create_engine(u: Any, connect_args: dict[str, Any] | None = None) -> Engine:
    """create_engine, with a missing driver or an unknown URL scheme said in one line."""
    try:
        return create_engine(u, connect_args=connect_args or {})
    except sa_exc.NoSuchModuleError:
        raise StoreError(f"unknown kind of database {u.drivername!r} in {u.render_as_string(hide_password=True)}") from None
    except ImportError as exc:
        raise StoreError(
            f"cannot use the {u.get_backend_name()} database {u.render_as_string(hide_password=True)}: "
            f"its driver is not installed ({exc})"
        ) from None


# pg_advisory_xact_lock key of schema changes (an arbitrary constant: "delibctl" in ASCII).
_SCHEMA_LOCK_KEY = 0x64656C6962637463


def lock_schema(conn: Connection) -> None:
    """Serialise schema changes (building a fresh store, `db upgrade`) until the transaction ends.

    On SQLite the write transaction's BEGIN IMMEDIATE already does. PostgreSQL takes no lock on
    a table that does not exist yet, so two processes building one fresh database would both
    run the migrations and one would fail half-way; a transaction-level advisory lock makes the
    second wait, and then see the first's schema and build nothing."""
    if conn.dialect.name == "postgresql":
        conn.exec_driver_sql(f"SELECT pg_advisory_xact_lock({_SCHEMA_LOCK_KEY})")


def _ours_or_empty(cur: Any) -> bool:
    names = {r[0] for r in cur.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    return not names or VERSION_TABLE in names


def read_only_url(u: Any, path: Path) -> Any:
    """The SQLite URL opening ``path`` read-only (a ``file:...?mode=ro`` URI): SQLite then
    refuses every write, creates no file and never checkpoints into the database, while a
    writer's commits (in its WAL) are still seen by each new transaction."""
    from urllib.parse import quote

    return u.set(database=f"file:{quote(str(path.resolve()))}", query={**u.query, "mode": "ro", "uri": "true"})


def make_engine(url: str, busy_timeout_ms: int, *, read_only: bool = False) -> Engine:
    """``read_only``: a connection that cannot write (SQLite: ``mode=ro``; PostgreSQL:
    ``default_transaction_read_only``), for a viewer that must never change the store."""
    path = sqlite_path(url)  # also: a URL that does not parse is a StoreError
    memory = path is None
    u = make_url(url)
    if u.get_backend_name() == "postgresql":
        return _create_engine(u, _postgres_connect_args(u, busy_timeout_ms, read_only))
    if u.get_backend_name() != "sqlite":
        return _create_engine(u)
    if read_only and path is not None and "mode" not in u.query:
        u = read_only_url(u, path)
    engine = _create_engine(u)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        # SQLAlchemy's documented recipe: stop sqlite3 emitting BEGIN itself, emit our own.
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        try:
            cur.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")  # first: the rest may wait
            cur.execute("PRAGMA foreign_keys = ON")
            if (not memory and not read_only
                    and str(cur.execute("PRAGMA journal_mode").fetchone()[0]).lower() != "wal" and _ours_or_empty(cur)):
                # (Another program's SQLite file is left as it is: opening it only to refuse it
                # must not rewrite its header.)
                try:
                    cur.execute("PRAGMA journal_mode = WAL")
                except sqlite3.OperationalError as exc:
                    # A read-only file stays readable in its own journal mode; writes will say so.
                    if not getattr(exc, "sqlite_errorname", "").startswith("SQLITE_READONLY"):
                        raise
            cur.execute("PRAGMA synchronous = NORMAL")
        finally:
            cur.close()

    writers: dict[int, sqlite3.Connection] = {}
    _WRITERS[engine] = writers

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        immediate = conn.get_execution_options().get(WRITE, False)
        raw = conn.connection.dbapi_connection
        if immediate and raw is not None:
            writers[id(raw)] = cast(sqlite3.Connection, raw)  # (marked before BEGIN: a signal may land just after it)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

    @event.listens_for(engine, "checkin")
    def _on_checkin(dbapi_conn: Any, _record: Any) -> None:
        # A signal landing as SQLAlchemy begins a COMMIT (before it runs) leaves its transaction
        # marked as ended, so the pool skips its reset and would keep the connection, write lock
        # and all, for the next checkout ("cannot start a transaction within a transaction").
        if dbapi_conn is not None:  # (None: invalidated, closed)
            _end_open_write(dbapi_conn)
        writers.pop(id(dbapi_conn), None)

    @event.listens_for(engine, "close")
    def _on_close(dbapi_conn: Any, _record: Any) -> None:
        # Just before SQLAlchemy closes it (as it does on invalidating it when a signal lands
        # mid-statement): a connection closed in its write while a statement of it is still
        # alive (in the interrupt's traceback) lingers, write lock and all, until that goes.
        _end_open_write(dbapi_conn)
        writers.pop(id(dbapi_conn), None)

    return engine


def _end_open_write(raw: sqlite3.Connection) -> None:
    """Roll back ``raw``'s transaction if one is open (a broken connection: nothing to do, its
    close is all that is left)."""
    with contextlib.suppress(sqlite3.Error):
        if raw.in_transaction:
            raw.rollback()


def end_abandoned_writes(engine: Engine) -> None:
    """Roll back every write transaction still open on ``engine``'s SQLite connections. Called as
    a write begins, when no write of the caller's can be open: a signal landing inside a write's
    machinery (SQLAlchemy's session, its pool) can leave a connection checked out in a
    transaction that only the interrupt's traceback still reaches, holding SQLite's write lock
    against the cleanup's own write (its finished trials, its run's status), which would wait
    until the retry time ran out. (Nothing on other databases.)

    A connection is looked at only while it is checked out and only if it began a write since
    (each session transaction checks one out), so a read open beside the caller is never cut.
    Only for a store used by one thread, as ours are: a write of another thread would be cut."""
    for raw in list(_WRITERS.get(engine, {}).values()):
        _end_open_write(raw)
