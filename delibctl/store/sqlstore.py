"""The SQL store: the one place delibctl reads and writes its database (after Optuna's RDBStorage).

A :class:`Store` owns an engine and hands out short sessions, one transaction per public call;
it implements :class:`delibctl.store.interface.ExperienceStore` on any database SQLAlchemy
speaks (SQLite and PostgreSQL today). Every database problem leaves here as a one-line
:class:`StoreError`.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Self

from sqlalchemy import Engine, select
from sqlalchemy import exc as sa_exc
from sqlalchemy.orm import Session, sessionmaker

from delibctl.store import fresh_sqlite
from delibctl.store.bookkeeping import Bookkeeping
from delibctl.store.engine import (
    BUSY_TIMEOUT_MS,
    VERSION_TABLE,
    WRITE,
    check_sqlite_file,
    end_abandoned_writes,
    lock_schema,
    make_engine,
    refuse_no_file,
    sqlite_path,
    where_of,
)
from delibctl.store.errors import StoreBusy, StoreError, translate_error
from delibctl.store.interface import ExperienceStore
from delibctl.store.models import ProfileSnapshot, Study
from delibctl.store.profilesets import ProfileSets
from delibctl.store.queries import StudyQueries
from delibctl.store.records import MergeReport
from delibctl.store.retry import Resolution, Resolver, Retry, retrying
from delibctl.store.rows import config_to_json, fit_int64, id_named, owning_study_id, utc_now
from delibctl.store.runs import RUN_RESOLVERS, RunRecords
from delibctl.store.trials import TRIAL_RESOLVERS, TrialRecords
from delibctl.store.versions import current_revision, head_revision, migrate, schema_problem, table_names

# A 'running' run whose heartbeat is older than this is taken as dead (its process was
# killed): shown as interrupted, and no longer holding its profile set ($DELIBCTL_STALE_S).
STALE_AFTER_S = 120.0


# Transient loss (store/retry.py): every call the interface names is retried, at its outermost
# level. After a COMMIT without an answer, a write is redone only if redoing it writes nothing new
# (these), or once its resolver (below) has found it not stored; any other is not retried then.
_REDO_SAFE = frozenset({"set_study_status", "set_run_status", "heartbeat", "mark_stale_runs", "ensure_profile_set",
                        "save_knowledge", "archive_study", "tag_study", "note_study"})
_RETRIED = frozenset(n for n, v in vars(ExperienceStore).items()
                     if callable(v) and not n.startswith("_") and n != "close")


def _study_stored(store: Store, *_: Any, name: str, **__: Any) -> Resolution:
    found = store.find_study(name)
    return found is not None, None if found is None else found.id


def _snapshot_stored(store: Store, name: str, label: str, run_id: int | None, trials_done: int,
                     *_: Any) -> Resolution:
    with store._read() as s:
        found = s.scalar(select(ProfileSnapshot.id).where(
            ProfileSnapshot.label == label, ProfileSnapshot.trials_done == trials_done,
            ProfileSnapshot.run_id.is_(None) if run_id is None else ProfileSnapshot.run_id == run_id))
    return found is not None, found


_RESOLVERS: dict[str, Resolver] = {**TRIAL_RESOLVERS, **RUN_RESOLVERS, "create_study": _study_stored,
                                   "snapshot_profiles": _snapshot_stored}


def release_statements(exc: BaseException) -> None:
    """Drop the locals of the finished frames ``exc`` (and what it was raised over) passed
    through: a statement a write left there (an INSERT ... RETURNING run, its rows not yet read,
    when a signal landed or an error was raised) keeps SQLite's write lock after its transaction
    is rolled back, even after SQLAlchemy has closed its connection, for as long as the exception
    lives: across the interrupt's cleanup write (or a retry), which then waits on its own
    process's lock (a `train` outlived SIGTERM in CI). The traceback itself, files and lines,
    stays as it was for whoever prints it."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:  # (a context chain can loop)
        seen.add(id(cause))
        traceback.clear_frames(cause.__traceback__)  # (frames still running are left alone)
        cause = cause.__context__


@retrying(_REDO_SAFE, _RESOLVERS, _RETRIED)
class Store(RunRecords, TrialRecords, StudyQueries, ProfileSets, Bookkeeping):
    """Engine, sessions and transactions of one delibctl database. Use :meth:`open`.

    Implements :class:`delibctl.store.interface.ExperienceStore`. This class holds the engine,
    the sessions, the schema check and the studies' creation; the rest comes from its parts, all
    running on its sessions:
    - runs (``create_run``, statuses, heartbeats, listing, stale runs): :class:`delibctl.store.runs.RunRecords`;
    - trials and samples (save, copy, reference, read): :class:`delibctl.store.trials.TrialRecords`;
    - study and report queries (``find_study``, ``batch_summary``, ...): :class:`delibctl.store.queries.StudyQueries`;
    - profile sets and knowledge: :class:`delibctl.store.profilesets.ProfileSets`;
    - renaming, deleting, archiving, tags and notes: :class:`delibctl.store.bookkeeping.Bookkeeping`.

    One Store per process (and per thread): open a new one in each worker rather than sharing
    one across ``fork``.
    """

    def __init__(self, engine: Engine, url: str, path: Path | None) -> None:
        self._engine = engine
        self._sessions = sessionmaker(engine, expire_on_commit=False)
        self.url = url
        self.path = path
        self._where = where_of(url, path)
        self.stale_after_s = STALE_AFTER_S
        self.retry = Retry()  # off until asked (the command line sets $DELIBCTL_RETRY_S)

    @property
    def retry_s(self) -> float:
        """How long a call retries a transient loss, from the first (0: not at all; store/retry.py)."""
        return self.retry.seconds

    @retry_s.setter
    def retry_s(self, seconds: float) -> None:
        self.retry.seconds = seconds

    # ----------------------------------------------------------------- lifecycle

    @classmethod
    def open(cls, url: str, *, create: bool, busy_timeout_ms: int = BUSY_TIMEOUT_MS,
             read_only: bool = False) -> Store:
        """Open the database at ``url``, which must be at this delibctl's schema head.

        ``create``: the caller writes, so a missing SQLite file is created at head. Without it a
        missing file is an error and nothing is created on disk. ``read_only``: every
        connection refuses writes (see :func:`~delibctl.store.engine.make_engine`); no
        migration is run, and a store not at head is refused as without ``create``.
        """
        create = create and not read_only
        path = sqlite_path(url)
        if path is not None:
            if create and not path.exists():
                if not path.parent.is_dir():
                    raise StoreError(
                        f"cannot create a database at {path}: folder {path.parent} does not exist"
                    )
            else:
                refuse_no_file(path, "run a command that writes, e.g. `delibctl train`, first")
                check_sqlite_file(path)
        store = cls(make_engine(url, busy_timeout_ms, read_only=read_only), url, path)
        try:
            # Two processes opening a new file at once: SQLite may refuse one at once, without
            # waiting (around the file's switch to WAL), so the wait is done here, within the
            # same busy timeout every other statement gets.
            deadline = time.monotonic() + busy_timeout_ms / 1000.0
            while True:
                try:
                    store._check_schema(create)
                    break
                except StoreBusy:
                    if time.monotonic() >= deadline:
                        raise
                    time.sleep(0.02)
        except BaseException:
            store.close()
            raise
        store.retry.connected = True  # from now on a loss is transient (opening is not retried)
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
                tables = table_names(conn)
                current = current_revision(conn) if VERSION_TABLE in tables else None
            if current == head:
                return
            if VERSION_TABLE in tables or tables or not create:
                raise schema_problem(self._where, tables, current, head)
            # Fresh: the schema the migrations build. A SQLite file gets it replayed from their
            # recorded result (store/fresh_sqlite.py: the same statements, without alembic);
            # PostgreSQL runs them.
            conn.execution_options(**{WRITE: True})
            with conn.begin():
                lock_schema(conn)
                if VERSION_TABLE not in table_names(conn):  # nobody built it while we waited
                    if conn.dialect.name == "sqlite" and fresh_sqlite.available(head):
                        fresh_sqlite.build(conn)
                    else:
                        migrate(conn, "head")

    @contextmanager
    def _errors(self) -> Iterator[None]:
        try:
            yield
        except sa_exc.DBAPIError as exc:
            raise translate_error(exc, self._where) from None

    @contextmanager
    def _write(self) -> Iterator[Session]:
        """One write transaction (BEGIN IMMEDIATE): committed if the block ends, else rolled back.
        A COMMIT that gets no answer is said with ``commit_unknown`` (see store/retry.py).

        A write a signal left open is rolled back first, and a write's block that raised has its
        statements released before the rollback: each would hold SQLite's write lock, with the
        interrupt's traceback alive, against the interrupt's own cleanup write (the finished
        trials, the run's status), which then waited until the retry time ran out (a ``train``
        outlived SIGTERM by a minute in CI; tests/test_store.py sweeps a signal over every
        point of a trial commit). See :func:`~delibctl.store.engine.end_abandoned_writes` and
        :func:`release_statements`."""
        end_abandoned_writes(self._engine)
        with self._errors(), self._sessions() as session:  # closing it rolls back what was not committed
            try:
                session.begin()
                session.connection(execution_options={WRITE: True})
                yield session
                try:
                    session.commit()
                except sa_exc.DBAPIError as exc:
                    said = translate_error(exc, self._where)
                    said.commit_unknown = True
                    raise said from None
            except BaseException as exc:
                release_statements(exc)  # before the session's close rolls back
                raise

    @contextmanager
    def _read(self) -> Iterator[Session]:
        with self._errors(), self._sessions.begin() as session:
            yield session

    @property
    def revision(self) -> str | None:
        with self._errors(), self._engine.connect() as conn:
            return current_revision(conn)

    def sqlite_settings(self) -> dict[str, object]:
        """The connection settings SQLite reports (journal mode, busy timeout, ...): what a test or a
        diagnosis reads to see the engine set them on every connection ({} on other databases)."""
        with self._errors(), self._engine.connect() as conn:
            if conn.dialect.name != "sqlite":
                return {}
            return {
                name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()
                for name in ("journal_mode", "busy_timeout", "foreign_keys", "synchronous")
            }

    # ----------------------------------------------------------------- studies and runs

    def create_study(self, *, name: str, config: Mapping[str, Any], seed: int, kind: str = "batch",
                     parent: str | None = None) -> int:
        """A named group of runs (issue 4); duplicate names are refused. ``kind`` is what it is
        (a registered study kind), ``parent`` the study it belongs to (which must exist)."""
        config_json = config_to_json(config)
        with self._write() as s:
            if id_named(s, Study, name) is not None:
                raise StoreError(f"a study named {name!r} already exists")
            parent_id = owning_study_id(s, parent, f"no study named {parent!r} for {name!r} to belong to")
            t = utc_now()
            study = Study(
                name=name,
                config_json=config_json,
                seed=fit_int64(seed, "seed"),
                status="running",
                created_at=t,
                updated_at=t,
                kind=kind,
                parent_id=parent_id,
            )
            s.add(study)
            s.flush()
            return study.id

    def merge_from(self, source: ExperienceStore, *, prefix: str = "") -> MergeReport:
        """Copy ``source``'s studies into this store in one transaction (delibctl/store/merge.py)."""
        # Imported here, not at the top: only a merge needs its 500 lines (merge.py imports
        # nothing of this module's, so either order of import is sound).
        from delibctl.store.merge import merge_into

        if not isinstance(source, Store):
            raise StoreError("db merge works between SQL stores (SQLite or PostgreSQL)")
        return merge_into(self, source, prefix)



