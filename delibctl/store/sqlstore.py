"""The SQL store: the one place delibctl reads and writes its database (after Optuna's RDBStorage).

A :class:`Store` owns an engine and hands out short sessions, one transaction per public call;
it implements :class:`delibctl.store.interface.ExperienceStore` on any database SQLAlchemy
speaks (SQLite and PostgreSQL today). Every database problem leaves here as a one-line
:class:`StoreError`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Self

import numpy as np
from sqlalchemy import Connection, Engine, case, func, insert, select, update
from sqlalchemy import exc as sa_exc
from sqlalchemy.orm import Session, sessionmaker

from delibctl.version import __version__
from delibctl.coordination.profiles import ProfileTable
from delibctl.store.bookkeeping import Bookkeeping
from delibctl.store.bulk import insert_samples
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
from delibctl.store.errors import StoreBusy, StoreError, translate_error
from delibctl.store.interface import ExperienceStore
from delibctl.store.retry import Resolution, Resolver, Retry, retrying
from delibctl.store.learners import lock_set, refuse_second_learner, refuse_while_learnt, still_the_learner
from delibctl.store.models import RUN_STATUSES, ProfileSnapshot, Run, Sample, Study, Trial
from delibctl.store.profilesets import ProfileSets
from delibctl.store.queries import StudyQueries
from delibctl.store.statuses import orphaned_running, settle_runs
from delibctl.store.records import MergeReport, RunInfo, TrialRow
from delibctl.store.reuse import ROWS_OF, reading, reference_run, row_owners
from delibctl.store.rows import (
    INT64,
    LAST_HEARD,
    check_finite,
    config_to_json,
    ensure_set,
    features_decoder,
    features_encoder,
    fit_int64,
    profile_table_rows,
    replace_entries,
    run_info,
    stale_cutoff,
    trial_row,
    utc_now,
)
from delibctl.store.versions import current_revision, head_revision, migrate, schema_problem, table_names

from delibctl.trial import TrialResult

# A 'running' run whose heartbeat is older than this is taken as dead (its process was
# killed): shown as interrupted, and no longer holding its profile set ($DELIBCTL_STALE_S).
STALE_AFTER_S = 120.0


def _checked_indices(batch: Sequence[tuple[int, TrialResult]]) -> list[int]:
    """The batch's trial indices, each given once, and its trials free of NaN and infinity
    (StoreError otherwise: nothing is written)."""
    indices = [i for i, _ in batch]
    if len(set(indices)) != len(indices):
        twice = sorted({i for i in indices if indices.count(i) > 1})
        raise StoreError(f"trial index {', '.join(map(str, twice))} given twice in one batch")
    for i, r in batch:
        check_finite(i, r)
    return indices


def _insert_trials(conn: Connection, run_id: int, indices: list[int], batch: Sequence[tuple[int, TrialResult]]) -> None:
    """The batch's trials and their samples as rows of run ``run_id``, refused if the run has
    any of those trial indices already."""
    stored = sorted(
        conn.scalars(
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
        conn.scalars(
            insert(Trial).returning(Trial.id, sort_by_parameter_order=True),
            [trial_row(run_id, i, r) for i, r in batch],
        )
    )
    encode = features_encoder()
    samples = [
        (tid, x.cycle, x.problem_class, x.process, x.budget_ms, x.error, -x.error, x.modelled_ms,
         x.wall_ms, x.exploration, x.acted, x.propensity, encode(x.features))
        for tid, (_, r) in zip(trial_ids, batch)
        for x in r.samples
    ]
    if samples:
        # Plain tuples (SAMPLE_COLUMNS' order) past SQLAlchemy's per-row dicts:
        # executemany on SQLite, COPY on PostgreSQL (bulk.py).
        insert_samples(conn, samples)


def _id_named(s: Session, model: type[Run | Study], name: str) -> int | None:
    """The id of the run or study called ``name``, None if there is none."""
    return s.scalar(select(model.id).where(model.name == name))


def _study_id(s: Session, name: str | None, missing: str) -> int | None:
    """The id of the study a new row belongs to (None: no study), StoreError(``missing``) if
    there is no study of that name."""
    if name is None:
        return None
    study_id = _id_named(s, Study, name)
    if study_id is None:
        raise StoreError(missing)
    return study_id


# Transient loss (store/retry.py): every call the interface names is retried, at its outermost
# level. After a COMMIT without an answer, a write is redone only if redoing it writes nothing new
# (these), or once its resolver (below) has found it not stored; any other is not retried then.
_REDO_SAFE = frozenset({"set_study_status", "set_run_status", "heartbeat", "mark_stale_runs", "ensure_profile_set",
                        "save_knowledge", "archive_study", "tag_study", "note_study"})
_RETRIED = frozenset(n for n, v in vars(ExperienceStore).items()
                     if callable(v) and not n.startswith("_") and n != "close")


def _trials_stored(store: Store, run_id: int, batch: Sequence[tuple[int, TrialResult]], *_: Any) -> Resolution:
    """save_trials is one transaction: all of its trials are stored, or none."""
    have = store.done_trial_indices(run_id) & {i for i, _ in batch}
    if have and len(have) != len({i for i, _ in batch}):  # cannot happen (one transaction); say so if it does
        raise StoreError(f"run {run_id}: only trials {sorted(have)} of an unanswered commit are stored")
    return bool(have), None


def _run_stored(store: Store, *_: Any, name: str, **__: Any) -> Resolution:
    """create_run (and create_study) refuse a name that exists: after an unanswered commit, a
    row of that name is the one the commit wrote (its first attempt had found no such row)."""
    found = store.find_run(name)
    return found is not None, None if found is None else found.id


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


def _copied(store: Store, source_run_id: int, run_id: int, indices: Sequence[int], profile_set: str | None,
            profiles: ProfileTable | None, *_: Any) -> Resolution:
    """copy_trials is one transaction too: all of its trials are stored (and the profiles it
    learnt are the set's), or none."""
    have = store.done_trial_indices(run_id) & set(indices)
    if have and len(have) != len(set(indices)):
        raise StoreError(f"run {run_id}: only trials {sorted(have)} of an unanswered commit are stored")
    if not have:
        return False, None
    return True, store.load_profiles(profile_set) if profiles is not None and profile_set is not None else None


def _referenced(store: Store, source_run_id: int, run_id: int, profile_set: str | None, profiles: ProfileTable | None,
                 *_: Any) -> Resolution:
    """reference_trials is one transaction: the run reads the source's rows (the source's
    source, one hop), or holds copies of them (a set reset since them), or nothing was written."""
    with store._read() as s:
        owners = row_owners(s, [source_run_id, run_id])
    referenced = run_id in owners and owners[run_id] != run_id and owners[run_id] == owners.get(source_run_id)
    if not referenced and not store.done_trial_indices(run_id):
        return False, None
    return True, store.load_profiles(profile_set) if profiles is not None and profile_set is not None else None


_RESOLVERS: dict[str, Resolver] = {"save_trials": _trials_stored, "copy_trials": _copied, "create_run": _run_stored,
                                   "create_study": _study_stored, "snapshot_profiles": _snapshot_stored,
                                   "reference_trials": _referenced}


@retrying(_REDO_SAFE, _RESOLVERS, _RETRIED)
class Store(StudyQueries, ProfileSets, Bookkeeping):
    """Engine, sessions and transactions of one delibctl database. Use :meth:`open`.

    Implements :class:`delibctl.store.interface.ExperienceStore`. Study and report queries
    (``find_study``, ``batch_summary``, ...) come from :class:`delibctl.store.queries.StudyQueries`
    and profile sets and knowledge from :class:`delibctl.store.profilesets.ProfileSets`, and
    renaming, deleting, archiving, tags and notes from :class:`delibctl.store.bookkeeping.Bookkeeping`,
    all running on this class's sessions.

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
            # Fresh: build it by running every migration, so there is one way to make a schema.
            conn.execution_options(**{WRITE: True})
            with conn.begin():
                lock_schema(conn)
                if VERSION_TABLE not in table_names(conn):  # nobody built it while we waited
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
        A COMMIT that gets no answer is said with ``commit_unknown`` (see store/retry.py)."""
        with self._errors(), self._sessions() as session:  # closing it rolls back what was not committed
            session.begin()
            session.connection(execution_options={WRITE: True})
            yield session
            try:
                session.commit()
            except sa_exc.DBAPIError as exc:
                said = translate_error(exc, self._where)
                said.commit_unknown = True
                raise said from None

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
            if _id_named(s, Study, name) is not None:
                raise StoreError(f"a study named {name!r} already exists")
            parent_id = _study_id(s, parent, f"no study named {parent!r} for {name!r} to belong to")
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
        provenance: Mapping[str, Any] | None = None,
    ) -> int:
        """Record a new run (status 'running', heartbeat now) and return its id; ``provenance``:
        where it runs (records.PROVENANCE_KEYS), gathered by the caller."""
        if not name:
            raise StoreError("a run needs a name")
        config_json = config_to_json(config)
        provenance_json = None if provenance is None else config_to_json(provenance)
        with self._write() as s:
            if _id_named(s, Run, name) is not None:
                raise StoreError(f"a run named {name!r} already exists (choose another name)")
            study_id = _study_id(s, study, f"no study named {study!r}")
            if learn and profile_set is not None:
                lock_set(s, profile_set)  # first: see learners.py
                refuse_second_learner(s, profile_set, self.stale_after_s)
            t = utc_now()
            run = Run(
                name=name,
                study_id=study_id,
                kind=kind,
                selector=selector,
                process=process,
                profile_set=profile_set,
                learn=learn,
                config_json=config_json,
                seed=fit_int64(seed, "seed"),
                run_index=run_index,
                trials_planned=trials_planned,
                package_version=__version__,
                status="running",
                created_at=t,
                updated_at=t,
                heartbeat_at=t,
                provenance_json=provenance_json,
            )
            s.add(run)
            s.flush()
            settle_runs(s, [run.id])  # its batch (and what the batch belongs to) is running
            return run.id

    def _run_query(self, run_ids: list[int] | None = None) -> Any:
        """Runs with their trial counts; ``run_ids``: only the trials stored under these runs are
        counted (the others' counts are 0; give the runs whose rows the listed runs read,
        reuse.row_owners), so that listing one batch's runs does not count the whole store's
        trials (0.3 s at 10^7 samples)."""
        counts = select(
            Trial.run_id.label("run_id"),
            func.count(Trial.id).label("done"),
            func.coalesce(func.sum(case((Trial.outcome == "intercepted", 1), else_=0)), 0).label("hits"),
        )
        if run_ids is not None:
            counts = counts.where(Trial.run_id.in_(run_ids))
        trials = counts.group_by(Trial.run_id).subquery()
        return (
            select(Run, Study.name, func.coalesce(trials.c.done, 0), func.coalesce(trials.c.hits, 0))
            .outerjoin(Study, Study.id == Run.study_id)
            .outerjoin(trials, trials.c.run_id == ROWS_OF)  # a referencing run counts its source's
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
                if INT64[0] <= int(name_or_id) <= INT64[1]:  # a bigger number is no row id
                    row = s.execute(q.where(Run.id == int(name_or_id))).first()
            if row is None:
                raise StoreError(f"no run named {name_or_id!r} (see `delibctl runs list`)")
            return run_info(*row)

    def list_runs(
        self, *, kind: str | None = None, study: str | None = None, status: str | None = None, parts: bool = False
    ) -> list[RunInfo]:
        """Every run, oldest first, with trial counts; optionally only those of one kind, one
        status, or one batch (``study``; with ``parts``, also those of every row recorded as
        its part, and their parts: a study's batches, a group's members' batches)."""
        with self._read() as s:
            if study is None:
                q = self._run_query()
            else:  # only the batch's trials are counted
                where = Study.id.in_(_with_parts(s, study)) if parts else Study.name == study
                ids = list(s.scalars(select(Run.id).join(Study, Study.id == Run.study_id).where(where)))
                q = self._run_query(sorted(set(row_owners(s, ids).values()))).where(where)
            if kind is not None:
                q = q.where(Run.kind == kind)
            if status is not None:
                q = q.where(Run.status == status)
            return [run_info(*row) for row in s.execute(q)]

    def check_no_other_learner(self, profile_set: str, batch: str) -> None:
        """Refuse (StoreError) while a live run of another batch learns into ``profile_set``.

        Two learners of one set would each update the profiles they loaded and the last commit
        would win, silently dropping the other's updates; so a set has one learner at a time.
        A run holds its set while it is 'running' and its heartbeat is younger than
        ``stale_after_s`` (the runs of ``batch`` itself are the ones a resume takes over).
        Checked again, atomically, when a learning run is created or resumed.
        """
        with self._read() as s:
            refuse_second_learner(s, profile_set, self.stale_after_s, batch=batch)

    def check_not_learnt_into(self, profile_set: str, action: str) -> None:
        """Refuse (StoreError) ``action`` ("reset", "import into") while a live run learns into
        the set; checked again, atomically, by :meth:`reset_profiles` and :meth:`replace_profiles`."""
        with self._read() as s:
            refuse_while_learnt(s, profile_set, self.stale_after_s, action)

    def set_run_status(self, run_id: int, status: str) -> None:
        if status not in RUN_STATUSES:
            raise ValueError(f"run status must be one of {', '.join(RUN_STATUSES)}, got {status!r}")
        with self._write() as s:
            if status == "running":  # resuming: a learning run takes its set back only if free
                row = s.execute(select(Run.profile_set, Run.learn).where(Run.id == run_id)).first()
                if row is not None and row.learn and row.profile_set is not None:
                    lock_set(s, row.profile_set)
                    refuse_second_learner(s, row.profile_set, self.stale_after_s, run_id=run_id)
            t = utc_now()
            done = s.execute(
                update(Run).where(Run.id == run_id).values(status=status, updated_at=t, heartbeat_at=t)
            )
            if done.rowcount == 0:  # type: ignore[attr-defined]
                raise StoreError(f"no run with id {run_id}")
            settle_runs(s, [run_id])

    def heartbeat(self, run_id: int) -> None:
        """Say the run is alive (a crashed run's heartbeat goes stale, see :meth:`mark_stale_runs`)."""
        with self._write() as s:
            done = s.execute(update(Run).where(Run.id == run_id).values(heartbeat_at=utc_now()))
            if done.rowcount == 0:  # type: ignore[attr-defined]
                raise StoreError(f"no run with id {run_id}")

    def done_trial_indices(self, run_id: int) -> set[int]:
        with self._read() as s:
            return set(s.scalars(select(Trial.trial_index).join(Run, reading(s, [run_id]))))

    def mark_stale_runs(self, max_age_s: float) -> list[str]:
        """Runs still 'running' whose heartbeat is older than ``max_age_s`` become 'interrupted'.

        Returns their names. A run from before heartbeats existed (revision 0001) is judged by
        its last update.
        """
        if not (math.isfinite(max_age_s) and max_age_s >= 0):
            raise ValueError(f"stale-run age must be a finite number of seconds >= 0, got {max_age_s}")
        cutoff = stale_cutoff(max_age_s)
        stale = select(Run.name).where(Run.status == "running", LAST_HEARD < cutoff).order_by(Run.id)

        def orphans(s: Session) -> list[int]:  # rows said running with nothing running in them
            return [sid for sid, _, updated in orphaned_running(s) if updated < cutoff]

        # Look first without the write lock: listing runs while a batch writes should not queue
        # behind it (or need a writable file) when nothing is stale.
        with self._read() as s:
            if s.scalar(stale.limit(1)) is None and not orphans(s):
                return []
        with self._write() as s:
            names = list(s.scalars(stale))
            if names:
                ids = list(s.scalars(select(Run.id).where(Run.name.in_(names))))
                s.execute(update(Run).where(Run.id.in_(ids)).values(status="interrupted", updated_at=utc_now()))
                settle_runs(s, ids)
            left = orphans(s)
            if left:
                s.execute(update(Study).where(Study.id.in_(left)).values(status="interrupted", updated_at=utc_now()))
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
        indices = _checked_indices(batch)
        profile_rows = profile_table_rows(profiles) if profiles is not None else None
        with self._write() as s:
            # Core statements on the session's connection: the ORM's per-statement work is most
            # of a batch's cost outside the rows themselves (docs/performance.md).
            conn = s.connection()
            was = conn.scalar(select(Run.status).where(Run.id == run_id))
            if was is None:
                raise StoreError(f"no run with id {run_id}")
            if self.retry.reconnected and profile_set is not None and profile_rows is not None:
                still_the_learner(s, run_id, profile_set, self.stale_after_s)
            if indices:
                _insert_trials(conn, run_id, indices, batch)
            if profile_rows is not None:
                assert profile_set is not None
                set_id = ensure_set(s, profile_set, alpha)
                replace_entries(s, set_id, profile_rows)
            # The heartbeat; a run marked stale (interrupted) while in fact alive is running again.
            alive = case((Run.status == "interrupted", "running"), else_=Run.status)
            conn.execute(
                update(Run)
                .where(Run.id == run_id)
                .values(heartbeat_at=utc_now(), updated_at=utc_now(), status=alive)
            )
            if was == "interrupted":
                settle_runs(s, [run_id])
        self.retry.reconnected = False

    def copy_trials(
        self,
        source_run_id: int,
        run_id: int,
        indices: Sequence[int],
        profile_set: str | None,
        profiles: ProfileTable | None,
        alpha: float | None,
    ) -> ProfileTable | None:
        """Store trials ``indices`` of another run, with their samples (every column, in order),
        as trials of ``run_id``, all or nothing (delibctl/store/reuse.py). With ``profiles`` (the
        set as it stands before them) the copied samples are learnt into a copy of it at
        ``alpha``, in their stored order, and the result becomes ``profile_set``'s rows in the same
        transaction and is returned: what save_trials stores after simulating those trials."""
        from delibctl.store.reuse import copy_trials

        if profiles is not None and (profile_set is None or alpha is None):
            raise ValueError("copy_trials: profiles given without a profile_set name and alpha")
        with self._write() as s:
            conn = s.connection()
            if conn.scalar(select(Run.status).where(Run.id == run_id)) is None:
                raise StoreError(f"no run with id {run_id}")
            if self.retry.reconnected and profile_set is not None and profiles is not None:
                still_the_learner(s, run_id, profile_set, self.stale_after_s)
            learnt = copy_trials(conn, source_run_id, run_id, indices)
            table = None
            if profiles is not None:
                assert profile_set is not None and alpha is not None
                table = profiles.copy()
                table.learn_all(learnt, alpha)
                replace_entries(s, ensure_set(s, profile_set, alpha), profile_table_rows(table))
            conn.execute(update(Run).where(Run.id == run_id).values(heartbeat_at=utc_now(), updated_at=utc_now()))
        self.retry.reconnected = False
        return table

    def reference_trials(self, source_run_id: int, run_id: int, profile_set: str | None,
                         profiles: ProfileTable | None, alpha: float | None,
                         snapshots: Sequence[tuple[str, int]] = ()) -> ProfileTable | None:
        """Make run ``run_id`` (no trials of its own yet) read every trial of the completed run
        ``source_run_id`` instead of storing copies (revision 0011, store/reuse.py); with
        ``profiles`` (the set before the run) its samples learnt into a copy at ``alpha``, a
        snapshot ``(label, trials done)`` of each of ``snapshots`` taken on the way, and the result
        stored as ``profile_set``'s rows and returned, one transaction: what copy_trials and
        snapshot_profiles at those checkpoints store, in one row's update and the set's rows."""
        if profiles is not None and (profile_set is None or alpha is None):
            raise ValueError("reference_trials: profiles given without a profile_set name and alpha")
        with self._write() as s:
            if s.scalar(select(Run.status).where(Run.id == run_id)) is None:
                raise StoreError(f"no run with id {run_id}")
            if self.retry.reconnected and profile_set is not None and profiles is not None:
                still_the_learner(s, run_id, profile_set, self.stale_after_s)
            learning = None if profiles is None else (profile_set, profiles, alpha)
            table = reference_run(s, source_run_id, run_id, learning, snapshots)  # type: ignore[arg-type]
            s.execute(update(Run).where(Run.id == run_id).values(heartbeat_at=utc_now(), updated_at=utc_now()))
        self.retry.reconnected = False
        return table

    def merge_from(self, source: ExperienceStore, *, prefix: str = "") -> MergeReport:
        """Copy ``source``'s studies into this store in one transaction (delibctl/store/merge.py)."""
        # Imported here, not at the top: only a merge needs its 500 lines (merge.py imports
        # nothing of this module's, so either order of import is sound).
        from delibctl.store.merge import merge_into

        if not isinstance(source, Store):
            raise StoreError("db merge works between SQL stores (SQLite or PostgreSQL)")
        return merge_into(self, source, prefix)

    def trials_for_runs(self, run_ids: Iterable[int]) -> list[TrialRow]:
        ids = list(run_ids)
        if not ids:
            return []
        cols = (
            Run.id,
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
                select(*cols).select_from(Trial).join(Run, reading(s, ids)).order_by(Run.id, Trial.trial_index)
            )
            # The 12 columns are TrialRow's fields in order. SQLAlchemy types a row of a select's first
            # 10 columns (then *tuple[Any, ...]), and mypy miscounts a star-argument of such a variadic
            # tuple (python/mypy#19692): a checker's false positive, not a missing argument.
            return [TrialRow(*row) for row in rows]  # type: ignore[call-arg]

    def samples_for_runs(self, run_ids: Iterable[int], *, acted_only: bool = False,
                         features: bool = False) -> np.ndarray:
        """The runs' samples as a numpy structured array, in (run, trial, cycle) order.

        Fields: run_id, trial_index, cycle, problem_class, process, budget_ms, error, acted,
        modelled_ms, propensity (NaN where not recorded); with ``features`` also ``features``
        (objects: the percept's raw features as a tuple of floats, None where not recorded).
        """
        ids = list(run_ids)
        rows: list[tuple[Any, ...]] = []
        if ids:
            q = (
                select(
                    Run.id,
                    Trial.trial_index,
                    Sample.cycle,
                    Sample.problem_class,
                    Sample.process,
                    Sample.budget_ms,
                    Sample.error,
                    Sample.acted,
                    Sample.modelled_ms,
                    Sample.propensity,
                    *((Sample.features_json,) if features else ()),
                )
                .select_from(Sample)
                .join(Trial, Trial.id == Sample.trial_id)
                .order_by(Run.id, Trial.trial_index, Sample.cycle, Sample.id)
            )
            if acted_only:
                q = q.where(Sample.acted.is_(True))
            with self._read() as s:
                q = q.join(Run, reading(s, ids))
                decode = features_decoder()
                rows = [(*r[:9], math.nan if r[9] is None else r[9], *((decode(r[10]),) if features else ()))
                        for r in s.execute(q)]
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
                ("modelled_ms", "f8"),
                ("propensity", "f8"),
                *((("features", "O"),) if features else ()),
            ]
        )
        return np.array(rows, dtype=dtype)


def _with_parts(s: Session, name: str) -> list[int]:
    """The ids of the study row ``name`` and of every row below it by parent (revision 0008)."""
    found = list(s.scalars(select(Study.id).where(Study.name == name)))
    frontier = found
    while frontier:  # a few levels at most: group -> study -> batch
        frontier = list(s.scalars(select(Study.id).where(Study.parent_id.in_(frontier))))
        found += frontier
    return found
