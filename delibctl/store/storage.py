"""The store: the one place delibctl reads and writes its database (after Optuna's RDBStorage).

A :class:`Store` owns an engine and hands out short sessions, one transaction per public call.
On SQLite every connection runs in WAL mode (readers never wait for the writer), waits up to a
busy timeout for the lock, enforces foreign keys, and writes in ``BEGIN IMMEDIATE``
transactions: the write lock is taken up front, so two delibctl processes writing at once queue
instead of one failing half-way through with a lock upgrade error. Every database problem leaves
here as a one-line :class:`StoreError`.

Schema revisions are alembic's, kept in the table ``delibctl_schema_version``. A fresh database
is built by running the migrations (``upgrade head``); an older one is refused until
:func:`upgrade` (``delibctl db upgrade``) has brought it forward; a newer one is refused outright.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import re
import shlex
import sqlite3
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np
from sqlalchemy import Connection, Engine, case, create_engine, delete, event, func, insert, select, update
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from delibctl import __version__
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.deliberation.knowledge import Knowledge
from delibctl.store.models import (
    RUN_STATUSES,
    KnowledgeRow,
    Profile,
    ProfileSet,
    ProfileSnapshot,
    Run,
    Sample,
    SnapshotEntry,
    Study,
    Trial,
)
from delibctl.store.queries import StudyQueries
from delibctl.trial import TrialResult

if TYPE_CHECKING:
    from alembic.config import Config as AlembicConfig
    from alembic.script import ScriptDirectory

ENV_VAR = "DELIBCTL_DB"
DEFAULT_URL = "sqlite:///./delibctl.db"
VERSION_TABLE = "delibctl_schema_version"
BUSY_TIMEOUT_MS = 10_000
# A 'running' run whose heartbeat is older than this is taken as dead (its process was
# killed): shown as interrupted, and no longer holding its profile set ($DELIBCTL_STALE_S).
STALE_AFTER_S = 120.0
_WRITE = "delibctl_write"  # connection execution option: begin with BEGIN IMMEDIATE
_INT64 = (-(2**63), 2**63 - 1)
_SQLITE_MAGIC = b"SQLite format 3\x00"


class StoreError(Exception):
    """A database problem, said in one line a user can act on."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))


@dataclass(frozen=True, slots=True)
class RunInfo:
    id: int
    name: str
    study: str | None
    kind: str
    selector: str
    process: str | None
    profile_set: str | None
    learn: bool
    config_json: str
    seed: int
    run_index: int
    trials_planned: int
    package_version: str
    status: str
    created_at: datetime  # aware, UTC
    updated_at: datetime
    heartbeat_at: datetime | None
    trials_done: int
    interceptions: int

    @property
    def config(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.config_json)
        return value


@dataclass(frozen=True, slots=True)
class TrialRow:
    run_id: int
    trial_index: int
    seed: int
    outcome: str
    duration_s: float
    steps: int
    extra_steps: int
    modelled_ms: float
    cycles: int
    touched: bool | None  # None: stored before revision 0004, not recorded
    goal_bound: bool | None
    reachable: bool | None


# --------------------------------------------------------------------------- URLs and files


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


def _check_sqlite_file(path: Path) -> None:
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


# --------------------------------------------------------------------------- alembic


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
HEAD_REVISION = "0004"


def _alembic_config() -> AlembicConfig:
    from alembic.config import Config as AlembicConfig

    cfg = AlembicConfig()
    cfg.set_main_option("script_location", str(_migrations_dir()).replace("%", "%%"))
    return cfg


def _scripts() -> ScriptDirectory:
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(_alembic_config())


def head_revision() -> str:
    return HEAD_REVISION


def _is_known(revision: str) -> bool:
    from alembic.util.exc import CommandError

    try:
        return _scripts().get_revision(revision) is not None
    except CommandError:
        return False


def _migrate(conn: Connection, target: str) -> None:
    from alembic import command

    cfg = _alembic_config()
    cfg.attributes["connection"] = conn
    command.upgrade(cfg, target)


def _current_revision(conn: Connection) -> str | None:
    """The revision recorded in the version table (alembic keeps one row per head; ours is linear)."""
    rows = [r[0] for r in conn.exec_driver_sql(f"SELECT version_num FROM {VERSION_TABLE}")]
    if len(rows) > 1:
        raise StoreError(f"schema revisions {', '.join(sorted(rows))} are all recorded as current: not a delibctl database")
    return rows[0] if rows else None


def _table_names(conn: Connection) -> set[str]:
    if conn.dialect.name == "sqlite":
        rows = conn.exec_driver_sql("SELECT name FROM sqlite_master WHERE type = 'table'")
        return {r[0] for r in rows if not r[0].startswith("sqlite_")}
    from sqlalchemy import inspect

    return set(inspect(conn).get_table_names())


# --------------------------------------------------------------------------- engines and errors


def _create_engine(u: Any) -> Engine:
    """create_engine, with a missing driver or an unknown URL scheme said in one line."""
    try:
        return create_engine(u)
    except sa_exc.NoSuchModuleError:
        raise StoreError(f"unknown kind of database {u.drivername!r} in {u.render_as_string(hide_password=True)}") from None
    except ImportError as exc:
        raise StoreError(
            f"cannot use the {u.get_backend_name()} database {u.render_as_string(hide_password=True)}: "
            f"its driver is not installed ({exc})"
        ) from None


def _ours_or_empty(cur: Any) -> bool:
    names = {r[0] for r in cur.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    return not names or VERSION_TABLE in names


def _make_engine(url: str, busy_timeout_ms: int) -> Engine:
    memory = sqlite_path(url) is None  # also: a URL that does not parse is a StoreError
    u = make_url(url)
    if u.get_backend_name() != "sqlite":
        return _create_engine(u)
    engine = _create_engine(u)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        # SQLAlchemy's documented recipe: stop sqlite3 emitting BEGIN itself, emit our own.
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        try:
            cur.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")  # first: the rest may wait
            cur.execute("PRAGMA foreign_keys = ON")
            if (not memory and str(cur.execute("PRAGMA journal_mode").fetchone()[0]).lower() != "wal"
                    and _ours_or_empty(cur)):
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

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        immediate = conn.get_execution_options().get(_WRITE, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

    return engine


def _translate(exc: sa_exc.DBAPIError, where: str) -> StoreError:
    orig = exc.orig
    name = str(getattr(orig, "sqlite_errorname", ""))
    text = str(orig).splitlines()[0] if str(orig) else orig.__class__.__name__
    if name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")) or "database is locked" in text:
        return StoreError("database is busy (another delibctl is writing); retry")
    if name.startswith("SQLITE_READONLY"):
        return StoreError(
            f"{where} is read-only: cannot write to it (check the permissions of the file and its folder)"
        )
    if name in ("SQLITE_NOTADB", "SQLITE_CORRUPT") or "not a database" in text or "malformed" in text:
        return StoreError(f"{where} is not a delibctl database ({text})")
    if name.startswith("SQLITE_CANTOPEN"):
        return StoreError(f"cannot open the database {where} ({text})")
    if name == "SQLITE_FULL":
        return StoreError(f"cannot write to {where}: the disk is full")
    if name.startswith(("SQLITE_CONSTRAINT_UNIQUE", "SQLITE_CONSTRAINT_PRIMARYKEY")):
        return StoreError(f"refusing to store a duplicate ({text})")
    if name.startswith("SQLITE_CONSTRAINT_NOTNULL"):
        return StoreError(f"cannot store a missing or NaN value ({text})")
    return StoreError(f"database error on {where}: {text}")


def _now() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)  # stored naive, always UTC


# When a run last said it was alive: its heartbeat, or for a run from before heartbeats
# existed (revision 0001) its last update.
_LAST_HEARD = func.coalesce(Run.heartbeat_at, Run.updated_at)


def _stale_cutoff(max_age_s: float) -> datetime:
    """Runs last heard from before this are taken as dead."""
    try:
        return _now() - timedelta(seconds=max_age_s)
    except OverflowError:  # older than any datetime: nothing can be that stale
        return datetime.min


def _aware(t: datetime | None) -> datetime | None:
    return None if t is None else t.replace(tzinfo=UTC)


def _int64(value: int, what: str) -> int:
    if not _INT64[0] <= value <= _INT64[1]:
        raise StoreError(f"{what} {value} does not fit in a signed 64-bit integer")
    return value


def _schema_problem(where: str, tables: set[str], current: str | None, head: str) -> StoreError:
    """Why a database that is not at ``head`` cannot be used as it is."""
    if VERSION_TABLE not in tables:
        if tables:
            return StoreError(f"{where} is not a delibctl database (no {VERSION_TABLE} table)")
        return StoreError(
            f"no delibctl data in {where} (empty database; run a command that writes, e.g. `delibctl train`, first)"
        )
    if current is None:
        return StoreError(f"{where} is not a delibctl database (no schema revision recorded)")
    if _is_known(current):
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
    nothing to copy (not a SQLite file). Downgrades are not supported: a database newer than this
    delibctl is refused, and going back means restoring a backup.
    """
    path = sqlite_path(url)
    where = str(path) if path is not None else make_url(url).render_as_string(hide_password=True)
    if path is not None:
        if path.is_dir():
            raise StoreError(f"{path} is a directory, not a delibctl database")
        if not path.exists():
            raise StoreError(f"no database at {path} (nothing to upgrade)")
        _check_sqlite_file(path)
    head = head_revision()
    engine = _make_engine(url, BUSY_TIMEOUT_MS)
    try:
        with engine.connect() as conn:
            conn.execution_options(**{_WRITE: True})
            with conn.begin():
                tables = _table_names(conn)
                current = _current_revision(conn) if VERSION_TABLE in tables else None
                if current == head:
                    return None
                if current is None or not _is_known(current):
                    raise _schema_problem(where, tables, current, head)
                backup = _backup(path, current, BUSY_TIMEOUT_MS) if path is not None else None
                _test_hold("backup")
                _migrate(conn, "head")
                _test_hold("migrated")
            return backup
    except sa_exc.DBAPIError as exc:
        raise _translate(exc, where) from None
    finally:
        engine.dispose()


# A test hook (tests/test_faults.py), like experiments/batch.py's DELIBCTL_TEST_HOLD_AFTER: set
# to "backup" or "migrated", `db upgrade` stops there (its backup written; every migration run,
# not yet committed) and waits to be signalled, so that a test's signal lands there however
# fast the machine is. Unset: no effect.
HOLD_UPGRADE_ENV = "DELIBCTL_TEST_HOLD_UPGRADE"


def _test_hold(point: str) -> None:
    if os.environ.get(HOLD_UPGRADE_ENV) != point:
        return
    print(f"held at {point} ({HOLD_UPGRADE_ENV})", file=sys.stderr, flush=True)
    until = time.monotonic() + 600.0
    while time.monotonic() < until:
        time.sleep(0.1)  # in short sleeps, as batch._hold does
    raise StoreError(f"{HOLD_UPGRADE_ENV}: held 600 s and was not signalled")


def stored_revision(url: str) -> str | None:
    """The schema revision the database records, read as it is (None: no database, or none recorded)."""
    path = sqlite_path(url)
    if path is not None and not path.is_file():
        return None
    engine = _make_engine(url, BUSY_TIMEOUT_MS)
    try:
        with engine.connect() as conn:
            return _current_revision(conn) if VERSION_TABLE in _table_names(conn) else None
    except sa_exc.DBAPIError as exc:
        raise _translate(exc, str(path) if path is not None else url) from None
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


# --------------------------------------------------------------------------- the store


class Store(StudyQueries):
    """Engine, sessions and transactions of one delibctl database. Use :meth:`open`.

    Study and report queries (``find_study``, ``batch_summary``, ...) come from
    :class:`delibctl.store.queries.StudyQueries`, which runs on this class's sessions.

    One Store per process (and per thread): open a new one in each worker rather than sharing
    one across ``fork``.
    """

    def __init__(self, engine: Engine, url: str, path: Path | None) -> None:
        self._engine = engine
        self._sessions = sessionmaker(engine, expire_on_commit=False)
        self.url = url
        self.path = path
        self._where = str(path) if path is not None else make_url(url).render_as_string(hide_password=True)
        self.stale_after_s = STALE_AFTER_S

    # ----------------------------------------------------------------- lifecycle

    @classmethod
    def open(cls, url: str, *, create: bool, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> Store:
        """Open the database at ``url``, which must be at this delibctl's schema head.

        ``create``: the caller writes, so a missing SQLite file is created at head. Without it a
        missing file is an error and nothing is created on disk.
        """
        path = sqlite_path(url)
        if path is not None:
            if path.is_dir():
                raise StoreError(f"{path} is a directory, not a delibctl database")
            if not path.exists():
                if not create:
                    raise StoreError(
                        f"no database at {path} (run a command that writes, e.g. `delibctl train`, first)"
                    )
                if not path.parent.is_dir():
                    raise StoreError(
                        f"cannot create a database at {path}: folder {path.parent} does not exist"
                    )
            else:
                _check_sqlite_file(path)
        store = cls(_make_engine(url, busy_timeout_ms), url, path)
        try:
            store._check_schema(create)
        except BaseException:
            store.close()
            raise
        return store

    def close(self) -> None:
        """Return every connection (SQLite then checkpoints and removes its WAL file)."""
        self._engine.dispose()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _check_schema(self, create: bool) -> None:
        head = head_revision()
        with self._errors(), self._engine.connect() as conn:
            with conn.begin():
                tables = _table_names(conn)
                current = _current_revision(conn) if VERSION_TABLE in tables else None
            if current == head:
                return
            if VERSION_TABLE in tables or tables or not create:
                raise _schema_problem(self._where, tables, current, head)
            # Fresh: build it by running every migration, so there is one way to make a schema.
            conn.execution_options(**{_WRITE: True})
            with conn.begin():
                if VERSION_TABLE not in _table_names(conn):  # nobody built it while we waited
                    _migrate(conn, "head")

    @contextmanager
    def _errors(self) -> Iterator[None]:
        try:
            yield
        except sa_exc.DBAPIError as exc:
            raise _translate(exc, self._where) from None

    @contextmanager
    def _write(self) -> Iterator[Session]:
        """One write transaction (BEGIN IMMEDIATE): committed if the block ends, else rolled back."""
        with self._errors(), self._sessions.begin() as session:
            session.connection(execution_options={_WRITE: True})
            yield session

    @contextmanager
    def _read(self) -> Iterator[Session]:
        with self._errors(), self._sessions.begin() as session:
            yield session

    @property
    def revision(self) -> str | None:
        with self._errors(), self._engine.connect() as conn:
            return _current_revision(conn)

    def sqlite_settings(self) -> dict[str, object]:
        """The connection settings SQLite reports (journal mode, busy timeout, ...), for `db info`."""
        with self._errors(), self._engine.connect() as conn:
            if conn.dialect.name != "sqlite":
                return {}
            return {
                name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()
                for name in ("journal_mode", "busy_timeout", "foreign_keys", "synchronous")
            }

    # ----------------------------------------------------------------- studies and runs

    def create_study(self, *, name: str, config: Mapping[str, Any], seed: int) -> int:
        """A named group of runs (issue 4); duplicate names are refused."""
        config_json = _config_json(config)
        with self._write() as s:
            if s.scalar(select(Study.id).where(Study.name == name)) is not None:
                raise StoreError(f"a study named {name!r} already exists")
            t = _now()
            study = Study(
                name=name,
                config_json=config_json,
                seed=_int64(seed, "seed"),
                status="running",
                created_at=t,
                updated_at=t,
            )
            s.add(study)
            s.flush()
            return study.id

    def create_run(
        self,
        *,
        name: str,
        kind: str,
        selector: str,
        process: str | None,
        profile_set: str | None,
        learn: bool,
        config: Mapping[str, Any],
        seed: int,
        run_index: int,
        trials_planned: int,
        study: str | None = None,
    ) -> int:
        """Record a new run (status 'running', heartbeat now) and return its id."""
        if not name:
            raise StoreError("a run needs a name")
        config_json = _config_json(config)
        with self._write() as s:
            if s.scalar(select(Run.id).where(Run.name == name)) is not None:
                raise StoreError(f"a run named {name!r} already exists (choose another name)")
            study_id = None
            if study is not None:
                study_id = s.scalar(select(Study.id).where(Study.name == study))
                if study_id is None:
                    raise StoreError(f"no study named {study!r}")
            if learn and profile_set is not None:
                self._refuse_second_learner(s, profile_set, None)
            t = _now()
            run = Run(
                name=name,
                study_id=study_id,
                kind=kind,
                selector=selector,
                process=process,
                profile_set=profile_set,
                learn=learn,
                config_json=config_json,
                seed=_int64(seed, "seed"),
                run_index=run_index,
                trials_planned=trials_planned,
                package_version=__version__,
                status="running",
                created_at=t,
                updated_at=t,
                heartbeat_at=t,
            )
            s.add(run)
            s.flush()
            return run.id

    def _run_query(self) -> Any:
        trials = (
            select(
                Trial.run_id.label("run_id"),
                func.count(Trial.id).label("done"),
                func.coalesce(func.sum(case((Trial.outcome == "intercepted", 1), else_=0)), 0).label("hits"),
            )
            .group_by(Trial.run_id)
            .subquery()
        )
        return (
            select(Run, Study.name, func.coalesce(trials.c.done, 0), func.coalesce(trials.c.hits, 0))
            .outerjoin(Study, Study.id == Run.study_id)
            .outerjoin(trials, trials.c.run_id == Run.id)
            .order_by(Run.id)
        )

    def get_run(self, name_or_id: str | int) -> RunInfo:
        """The run of that name, or else (for a number) of that id."""
        with self._read() as s:
            q = self._run_query()
            row = None
            if isinstance(name_or_id, str):
                row = s.execute(q.where(Run.name == name_or_id)).first()
            if row is None and (isinstance(name_or_id, int) or name_or_id.isdigit()):
                if _INT64[0] <= int(name_or_id) <= _INT64[1]:  # a bigger number is no row id
                    row = s.execute(q.where(Run.id == int(name_or_id))).first()
            if row is None:
                raise StoreError(f"no run named {name_or_id!r} (see `delibctl runs list`)")
            return _run_info(*row)

    def list_runs(
        self, *, kind: str | None = None, study: str | None = None, status: str | None = None, parts: bool = False
    ) -> list[RunInfo]:
        """Every run, oldest first, with trial counts; optionally only those of one kind, one
        status, or one batch (``study``; with ``parts``, also the batches ``<study>:...`` a
        study made)."""
        with self._read() as s:
            q = self._run_query()
            if kind is not None:
                q = q.where(Run.kind == kind)
            if status is not None:
                q = q.where(Run.status == status)
            if study is not None:
                mine = Study.name == study
                if parts:
                    mine = mine | Study.name.startswith(f"{study}:", autoescape=True)
                q = q.where(mine)
            return [_run_info(*row) for row in s.execute(q)]

    def check_no_other_learner(self, profile_set: str, batch: str) -> None:
        """Refuse (StoreError) while a live run of another batch learns into ``profile_set``.

        Two learners of one set would each update the profiles they loaded and the last commit
        would win, silently dropping the other's updates; so a set has one learner at a time.
        A run holds its set while it is 'running' and its heartbeat is younger than
        ``stale_after_s`` (the runs of ``batch`` itself are the ones a resume takes over).
        Checked again, atomically, when a learning run is created or resumed.
        """
        with self._read() as s:
            self._refuse_second_learner(s, profile_set, None, batch)

    def _live_learner(
        self, s: Session, profile_set: str, run_id: int | None = None, batch: str | None = None
    ) -> tuple[str, float] | None:
        """(name, seconds since last heard from) of a live run learning into the set, if any,
        leaving out run ``run_id`` and the runs of ``batch``."""
        # Live: running, and heard from since the cutoff (the same test that marks runs stale).
        q = select(Run.name, _LAST_HEARD).where(Run.profile_set == profile_set, Run.learn.is_(True),
                                                Run.status == "running", _LAST_HEARD >= _stale_cutoff(self.stale_after_s))
        if run_id is not None:
            q = q.where(Run.id != run_id)
        if batch is not None:
            ours = select(Study.id).where(Study.name == batch).scalar_subquery()
            q = q.where(func.coalesce(Run.study_id, -1) != func.coalesce(ours, -2))
        live = s.execute(q.order_by(Run.id).limit(1)).first()
        if live is None:
            return None
        return live[0], max((_now() - live[1]).total_seconds(), 0.0)

    def _refuse_second_learner(self, s: Session, profile_set: str, run_id: int | None, batch: str | None = None) -> None:
        live = self._live_learner(s, profile_set, run_id, batch)
        if live is not None:
            raise StoreError(
                f"profile set {profile_set!r} is being learnt into by run {live[0]!r} (last heard from "
                f"{live[1]:.0f} s ago): wait for it, or learn into another set"
            )

    def _refuse_while_learnt(self, s: Session, profile_set: str, action: str) -> None:
        """A reset or import of a set a live run learns into would be undone, silently, by that
        run's next commit (it writes the whole set as it has learnt it): refuse it instead."""
        live = self._live_learner(s, profile_set)
        if live is None:
            return
        run, age = live
        left = max(self.stale_after_s - age, 0.0)
        raise StoreError(
            f"cannot {action} profile set {profile_set!r}: run {run!r} is learning into it (last heard from "
            f"{age:.0f} s ago) and its next commit would undo the {action.split()[0]}; wait for it to finish, "
            f"or if its process died, retry in {left:.0f} s, when it counts as stale "
            f"(no heartbeat for {self.stale_after_s:g} s, $DELIBCTL_STALE_S)"
        )

    def check_not_learnt_into(self, profile_set: str, action: str) -> None:
        """Refuse (StoreError) ``action`` ("reset", "import into") while a live run learns into
        the set; checked again, atomically, by :meth:`reset_profiles` and :meth:`replace_profiles`."""
        with self._read() as s:
            self._refuse_while_learnt(s, profile_set, action)

    def set_run_status(self, run_id: int, status: str) -> None:
        if status not in RUN_STATUSES:
            raise ValueError(f"run status must be one of {', '.join(RUN_STATUSES)}, got {status!r}")
        with self._write() as s:
            if status == "running":  # resuming: a learning run takes its set back only if free
                row = s.execute(select(Run.profile_set, Run.learn).where(Run.id == run_id)).first()
                if row is not None and row.learn and row.profile_set is not None:
                    self._refuse_second_learner(s, row.profile_set, run_id)
            t = _now()
            done = s.execute(
                update(Run).where(Run.id == run_id).values(status=status, updated_at=t, heartbeat_at=t)
            )
            if done.rowcount == 0:  # type: ignore[attr-defined]
                raise StoreError(f"no run with id {run_id}")

    def heartbeat(self, run_id: int) -> None:
        """Say the run is alive (a crashed run's heartbeat goes stale, see :meth:`mark_stale_runs`)."""
        with self._write() as s:
            done = s.execute(update(Run).where(Run.id == run_id).values(heartbeat_at=_now()))
            if done.rowcount == 0:  # type: ignore[attr-defined]
                raise StoreError(f"no run with id {run_id}")

    def done_trial_indices(self, run_id: int) -> set[int]:
        with self._read() as s:
            return set(s.scalars(select(Trial.trial_index).where(Trial.run_id == run_id)))

    def mark_stale_runs(self, max_age_s: float) -> list[str]:
        """Runs still 'running' whose heartbeat is older than ``max_age_s`` become 'interrupted'.

        Returns their names. A run from before heartbeats existed (revision 0001) is judged by
        its last update.
        """
        if not (math.isfinite(max_age_s) and max_age_s >= 0):
            raise ValueError(f"stale-run age must be a finite number of seconds >= 0, got {max_age_s}")
        stale = select(Run.name).where(Run.status == "running", _LAST_HEARD < _stale_cutoff(max_age_s)).order_by(Run.id)
        # Look first without the write lock: listing runs while a batch writes should not queue
        # behind it (or need a writable file) when nothing is stale.
        with self._read() as s:
            if s.scalar(stale.limit(1)) is None:
                return []
        with self._write() as s:
            names = list(s.scalars(stale))
            if names:
                s.execute(
                    update(Run).where(Run.name.in_(names)).values(status="interrupted", updated_at=_now())
                )
            return names

    # ----------------------------------------------------------------- trials and samples

    def save_trials(
        self,
        run_id: int,
        batch: Sequence[tuple[int, TrialResult]],
        profile_set: str | None,
        profiles: ProfileTable | None,
        alpha: float | None,
    ) -> None:
        """Store trials (index, result) with all their samples, and the learnt profiles, atomically.

        One transaction: either every trial, sample and profile row of the call is stored, or
        none is. A trial index the run already has (or one given twice) is refused with nothing
        written, so a resumed run can never store a trial twice. So is a trial holding a NaN or
        infinite number (its duration, modelled time, or any sample's error, budget or times).
        ``profiles``, if given, become the stored rows of ``profile_set`` (created with ``alpha``
        if new).
        """
        if profiles is not None and profile_set is None:
            raise ValueError("save_trials: profiles given without a profile_set name")
        indices = [i for i, _ in batch]
        if len(set(indices)) != len(indices):
            twice = sorted({i for i in indices if indices.count(i) > 1})
            raise StoreError(f"trial index {', '.join(map(str, twice))} given twice in one batch")
        for i, r in batch:
            _check_finite(i, r)
        profile_rows = _profile_rows(profiles) if profiles is not None else None
        with self._write() as s:
            if s.scalar(select(Run.id).where(Run.id == run_id)) is None:
                raise StoreError(f"no run with id {run_id}")
            if indices:
                stored = sorted(
                    s.scalars(
                        select(Trial.trial_index).where(
                            Trial.run_id == run_id, Trial.trial_index.in_(indices)
                        )
                    )
                )
                if stored:
                    raise StoreError(
                        f"run {run_id} already has trial {', '.join(map(str, stored))} stored; "
                        "refusing to store it twice"
                    )
                trial_ids = list(
                    s.scalars(
                        insert(Trial).returning(Trial.id, sort_by_parameter_order=True),
                        [_trial_row(run_id, i, r) for i, r in batch],
                    )
                )
                samples = [
                    {
                        "trial_id": tid,
                        "cycle": x.cycle,
                        "problem_class": x.problem_class,
                        "process": x.process,
                        "budget_ms": x.budget_ms,
                        "error": x.error,
                        "reward": -x.error,
                        "modelled_ms": x.modelled_ms,
                        "wall_ms": x.wall_ms,
                        "exploration": x.exploration,
                        "acted": x.acted,
                    }
                    for tid, (_, r) in zip(trial_ids, batch)
                    for x in r.samples
                ]
                if samples:
                    # A Core insert of the table (one executemany) rather than the ORM entity's
                    # bulk path: same SQL, half the Python per row (benchmarks/bench_store.py).
                    s.execute(insert(Sample.__table__), samples)
            if profile_rows is not None:
                assert profile_set is not None
                set_id = _ensure_set(s, profile_set, alpha)
                _replace_entries(s, set_id, profile_rows)
            # The heartbeat; a run marked stale (interrupted) while in fact alive is running again.
            alive = case((Run.status == "interrupted", "running"), else_=Run.status)
            s.execute(
                update(Run).where(Run.id == run_id).values(heartbeat_at=_now(), updated_at=_now(), status=alive)
            )

    def trials_for_runs(self, run_ids: Iterable[int]) -> list[TrialRow]:
        ids = list(run_ids)
        if not ids:
            return []
        cols = (
            Trial.run_id,
            Trial.trial_index,
            Trial.seed,
            Trial.outcome,
            Trial.duration_s,
            Trial.steps,
            Trial.extra_steps,
            Trial.modelled_ms,
            Trial.cycles,
            Trial.touched,
            Trial.goal_bound,
            Trial.reachable,
        )
        with self._read() as s:
            rows = s.execute(
                select(*cols).where(Trial.run_id.in_(ids)).order_by(Trial.run_id, Trial.trial_index)
            )
            return [TrialRow(*row) for row in rows]

    def samples_for_runs(self, run_ids: Iterable[int], *, acted_only: bool = False) -> np.ndarray:
        """The runs' samples as a numpy structured array, in (run, trial, cycle) order.

        Fields: run_id, trial_index, cycle, problem_class, process, budget_ms, error, acted.
        """
        ids = list(run_ids)
        rows: list[tuple[Any, ...]] = []
        if ids:
            q = (
                select(
                    Trial.run_id,
                    Trial.trial_index,
                    Sample.cycle,
                    Sample.problem_class,
                    Sample.process,
                    Sample.budget_ms,
                    Sample.error,
                    Sample.acted,
                )
                .join(Trial, Trial.id == Sample.trial_id)
                .where(Trial.run_id.in_(ids))
                .order_by(Trial.run_id, Trial.trial_index, Sample.cycle, Sample.id)
            )
            if acted_only:
                q = q.where(Sample.acted.is_(True))
            with self._read() as s:
                rows = [tuple(r) for r in s.execute(q)]
        width = max((len(r[4]) for r in rows), default=1)
        dtype = np.dtype(
            [
                ("run_id", "i8"),
                ("trial_index", "i8"),
                ("cycle", "i4"),
                ("problem_class", "i4"),
                ("process", f"U{width}"),
                ("budget_ms", "f8"),
                ("error", "f8"),
                ("acted", "?"),
            ]
        )
        return np.array(rows, dtype=dtype)

    # ----------------------------------------------------------------- profiles

    def ensure_profile_set(self, name: str, alpha: float | None) -> int:
        """The set's id, creating it (with ``alpha``) if it does not exist yet."""
        with self._write() as s:
            return _ensure_set(s, name, alpha)

    def profile_set_names(self) -> list[tuple[str, int, int]]:
        """(name, entries, samples learnt) of every profile set, by name."""
        q = (
            select(ProfileSet.name, func.count(Profile.id), func.coalesce(func.sum(Profile.count), 0))
            .outerjoin(Profile, Profile.set_id == ProfileSet.id)
            .group_by(ProfileSet.id)
            .order_by(ProfileSet.name)
        )
        with self._read() as s:
            return [(n, int(e), int(c)) for n, e, c in s.execute(q)]

    def require_profile_set(self, name: str) -> None:
        """Refuse (StoreError, naming the sets there are) a set this store does not have."""
        with self._read() as s:
            _set_id(s, name)

    def load_profiles(self, name: str) -> ProfileTable:
        with self._read() as s:
            set_id = _set_id(s, name)
            rows = s.execute(
                select(
                    Profile.problem_class, Profile.process, Profile.budget_ms, Profile.q, Profile.count
                ).where(Profile.set_id == set_id)
            )
            return ProfileTable({(c, d, t): ProcessProfile(q, n) for c, d, t, q, n in rows})

    def reset_profiles(self, name: str) -> None:
        """Forget what the set has learnt (entries and snapshots); runs and samples stay.

        A start marker is left (see :func:`_mark_start`) so `db check` knows which samples the
        set's entries must be a replay of. Refused while a live run learns into the set."""
        with self._write() as s:
            set_id = _set_id(s, name)
            self._refuse_while_learnt(s, name, "reset")
            snaps = select(ProfileSnapshot.id).where(ProfileSnapshot.set_id == set_id)
            s.execute(delete(SnapshotEntry).where(SnapshotEntry.snapshot_id.in_(snaps)))
            s.execute(delete(ProfileSnapshot).where(ProfileSnapshot.set_id == set_id))
            s.execute(delete(Profile).where(Profile.set_id == set_id))
            s.execute(update(ProfileSet).where(ProfileSet.id == set_id).values(updated_at=_now()))
            _mark_start(s, set_id, "(reset)", [])

    def replace_profiles(self, name: str, profiles: ProfileTable, alpha: float | None = None) -> None:
        """Make the set's entries exactly ``profiles`` (creating the set if needed): import.
        Refused while a live run learns into the set."""
        rows = _profile_rows(profiles)
        with self._write() as s:
            self._refuse_while_learnt(s, name, "import into")
            set_id = _ensure_set(s, name, alpha)
            _replace_entries(s, set_id, rows)
            _mark_start(s, set_id, "(import)", rows)

    def snapshot_profiles(
        self, name: str, label: str, run_id: int | None, trials_done: int, profiles: ProfileTable
    ) -> int:
        """Keep a copy of the set as it stands after ``trials_done`` trials; returns its id."""
        rows = _profile_rows(profiles)
        with self._write() as s:
            snap = ProfileSnapshot(
                set_id=_set_id(s, name),
                run_id=run_id,
                label=label,
                trials_done=trials_done,
                created_at=_now(),
            )
            s.add(snap)
            s.flush()
            if rows:
                s.execute(insert(SnapshotEntry.__table__), [{"snapshot_id": snap.id, **r} for r in rows])
            return snap.id

    def load_snapshots(self, name: str) -> list[tuple[str, int, ProfileTable]]:
        """(label, trials_done, profiles) of every snapshot of the set, in the order taken."""
        with self._read() as s:
            set_id = _set_id(s, name)
            snaps = list(
                s.execute(
                    select(ProfileSnapshot.id, ProfileSnapshot.label, ProfileSnapshot.trials_done)
                    .where(ProfileSnapshot.set_id == set_id, ProfileSnapshot.trials_done >= 0)  # no markers
                    .order_by(ProfileSnapshot.id)
                )
            )
            tables: dict[int, dict[tuple[int, str, float], ProcessProfile]] = {sid: {} for sid, _, _ in snaps}
            rows = s.execute(
                select(
                    SnapshotEntry.snapshot_id,
                    SnapshotEntry.problem_class,
                    SnapshotEntry.process,
                    SnapshotEntry.budget_ms,
                    SnapshotEntry.q,
                    SnapshotEntry.count,
                ).where(SnapshotEntry.snapshot_id.in_([sid for sid, _, _ in snaps]))
            )
            for sid, c, d, t, q, n in rows:
                tables[sid][(c, d, t)] = ProcessProfile(q, n)
            return [(label, done, ProfileTable(tables[sid])) for sid, label, done in snaps]

    # ----------------------------------------------------------------- knowledge

    def save_knowledge(self, knowledge: Knowledge) -> str:
        """Store a knowledge base once (by the sha256 of its JSON); returns that digest."""
        text = knowledge.to_json()
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        with self._write() as s:
            if s.scalar(select(KnowledgeRow.id).where(KnowledgeRow.digest == digest)) is None:
                s.add(
                    KnowledgeRow(
                        seed=_int64(knowledge.seed, "knowledge seed"),
                        digest=digest,
                        json=text,
                        created_at=_now(),
                    )
                )
        return digest

    def load_knowledge(self, seed: int, *, digest: str | None = None) -> Knowledge | None:
        """The most recently stored knowledge of that seed (or the one with that digest), if any.

        Knowledge also depends on the world and process settings; a caller that may have changed
        them should keep and pass the digest.
        """
        q = (
            select(KnowledgeRow.json)
            .where(KnowledgeRow.seed == seed)
            .order_by(KnowledgeRow.id.desc())
            .limit(1)
        )
        if digest is not None:
            q = q.where(KnowledgeRow.digest == digest)
        with self._read() as s:
            text = s.scalar(q)
        if text is None:
            return None
        try:
            return Knowledge.from_json(text)
        except ValueError as exc:
            raise StoreError(f"stored knowledge of seed {seed} is unreadable ({exc})") from None


# --------------------------------------------------------------------------- row helpers


def _config_json(config: Mapping[str, Any]) -> str:
    try:
        return json.dumps(config, allow_nan=False)  # floats as repr: exact round trip
    except (TypeError, ValueError) as exc:
        raise StoreError(f"cannot store the configuration as JSON ({exc})") from None


def _check_finite(index: int, r: TrialResult) -> None:
    """Refuse a trial with a NaN or infinite number (NaN would be stored as NULL, inf as inf).

    One sum first (any NaN or inf makes it non-finite), the field by field search only then.
    """
    total = r.duration_s + r.modelled_ms + sum(x.error + x.budget_ms + x.modelled_ms + x.wall_ms for x in r.samples)
    if math.isfinite(total):
        return
    fields = [("duration_s", r.duration_s), ("modelled_ms", r.modelled_ms)] + [
        (f"sample {k} {name}", getattr(x, name))
        for k, x in enumerate(r.samples)
        for name in ("error", "budget_ms", "modelled_ms", "wall_ms")
    ]
    for name, value in fields:
        if not math.isfinite(value):
            raise StoreError(f"trial {index}: {name} is {value!r}: refusing to store a NaN or infinite number")


def _trial_row(run_id: int, index: int, r: TrialResult) -> dict[str, Any]:
    return {
        "run_id": run_id,
        "trial_index": index,
        "seed": _int64(r.seed, "trial seed"),
        "outcome": r.outcome,
        "duration_s": r.duration_s,
        "steps": r.steps,
        "extra_steps": r.extra_steps,
        "modelled_ms": r.modelled_ms,
        "cycles": len(r.cycles),
        "touched": r.touched,
        "goal_bound": r.goal_bound,
        "reachable": r.reachable,
    }


def _profile_rows(profiles: ProfileTable) -> list[dict[str, Any]]:
    rows = []
    for (c, d, t), p in profiles:
        # NaN would be stored as NULL and inf is no expected error: neither is a profile.
        if not math.isfinite(p.q) or p.count < 0:
            raise StoreError(f"cannot store profile ({c}, {d}, {t:g} ms): q={p.q!r}, count={p.count}")
        rows.append({"problem_class": c, "process": d, "budget_ms": t, "q": p.q, "count": p.count})
    return rows


def _set_id(s: Session, name: str) -> int:
    set_id = s.scalar(select(ProfileSet.id).where(ProfileSet.name == name))
    if set_id is None:
        raise no_profile_set(name, list(s.scalars(select(ProfileSet.name).order_by(ProfileSet.name))))
    return set_id


_PLAIN_NAME = re.compile(r"[\w.:@+-]+")
_SETS_SHOWN = 10


def no_profile_set(name: str, have: Sequence[str]) -> StoreError:
    """The one message for a profile set that is not there: the sets there are, and how to
    make this one (every command that needs a set says the same)."""
    shown = [n if _PLAIN_NAME.fullmatch(n) else repr(n) for n in have[:_SETS_SHOWN]]
    if len(have) > _SETS_SHOWN:
        shown.append(f"and {len(have) - _SETS_SHOWN} more (`delibctl profiles list`)")
    where = f"sets in this store: {', '.join(shown)}" if have else "this store has no profile sets yet"
    return StoreError(
        f"no profile set named {name!r} ({where}; train one with `delibctl train --profiles {shlex.quote(name)}`)"
    )


def _ensure_set(s: Session, name: str, alpha: float | None) -> int:
    row = s.execute(select(ProfileSet.id, ProfileSet.alpha).where(ProfileSet.name == name)).first()
    t = _now()
    if row is None:
        ps = ProfileSet(name=name, alpha=alpha, created_at=t, updated_at=t)
        s.add(ps)
        s.flush()
        return ps.id
    set_id, stored_alpha = row
    values: dict[str, Any] = {"updated_at": t}
    if stored_alpha is None and alpha is not None:
        values["alpha"] = alpha  # an imported set learns its alpha when training resumes
    s.execute(update(ProfileSet).where(ProfileSet.id == set_id).values(**values))
    return set_id


def _replace_entries(s: Session, set_id: int, rows: list[dict[str, Any]]) -> None:
    # Delete-and-insert in the caller's transaction: the stored set equals the table exactly,
    # in any dialect, and at most 72 classes x 7 arms = 504 rows it costs next to nothing.
    s.execute(delete(Profile).where(Profile.set_id == set_id))
    if rows:
        s.execute(insert(Profile.__table__), [{"set_id": set_id, **r} for r in rows])


def _mark_start(s: Session, set_id: int, label: str, rows: list[dict[str, Any]]) -> None:
    """Record that the set starts afresh here (a reset, or an import of ``rows``).

    A *start marker* is a snapshot with no run and a negative ``trials_done``: ``-1 - w``, where
    ``w`` is the highest sample id stored at that moment, so the set's entries from then on must
    be ``rows`` plus a replay of the samples after ``w`` of the runs that learn into it (checked
    by `db check`, delibctl/store/check.py). Markers are left out of :meth:`Store.load_snapshots`
    and of the reports (they belong to no run).
    """
    watermark = s.scalar(select(func.max(Sample.id))) or 0
    snap = ProfileSnapshot(set_id=set_id, run_id=None, label=label, trials_done=-1 - watermark, created_at=_now())
    s.add(snap)
    s.flush()
    if rows:
        s.execute(insert(SnapshotEntry.__table__), [{"snapshot_id": snap.id, **r} for r in rows])


def _run_info(run: Run, study: str | None, done: int, hits: int) -> RunInfo:
    created = _aware(run.created_at)
    updated = _aware(run.updated_at)
    assert created is not None and updated is not None
    return RunInfo(
        id=run.id,
        name=run.name,
        study=study,
        kind=run.kind,
        selector=run.selector,
        process=run.process,
        profile_set=run.profile_set,
        learn=run.learn,
        config_json=run.config_json,
        seed=run.seed,
        run_index=run.run_index,
        trials_planned=run.trials_planned,
        package_version=run.package_version,
        status=run.status,
        created_at=created,
        updated_at=updated,
        heartbeat_at=_aware(run.heartbeat_at),
        trials_done=int(done),
        interceptions=int(hits),
    )
