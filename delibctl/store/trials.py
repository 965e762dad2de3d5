"""Trials and their samples: a batch stored (``save_trials``), another run's trials stored as a
run's own (``copy_trials``) or read where they are (``reference_trials``, revision 0011), and
both read back in (run, trial, cycle) order for the summaries, reports and exports.

Mixed into :class:`delibctl.store.sqlstore.Store`, whose sessions (``_read``, ``_write``) and
retry state it uses. Every write is one transaction; each has a resolver below for a commit whose
answer was lost (store/retry.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy import Connection, case, insert, select, update

from delibctl.coordination.profiles import ProfileTable
from delibctl.store.bulk import insert_samples
from delibctl.store.errors import StoreError
from delibctl.store.learners import still_the_learner
from delibctl.store.models import Run, Sample, Trial
from delibctl.store.records import TrialRow
from delibctl.store.retry import Resolution, Resolver
from delibctl.store.reuse import reading, reference_run
from delibctl.store.rows import (
    check_finite,
    ensure_set,
    features_decoder,
    features_encoder,
    profile_table_rows,
    replace_entries,
    trial_row,
    utc_now,
)
from delibctl.store.statuses import settle_runs
from delibctl.trial import TrialResult

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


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


def _trials_stored(store: ExperienceStore, run_id: int, batch: Sequence[tuple[int, TrialResult]], *_: Any) -> Resolution:
    """save_trials is one transaction: all of its trials are stored, or none."""
    have = store.done_trial_indices(run_id) & {i for i, _ in batch}
    if have and len(have) != len({i for i, _ in batch}):  # cannot happen (one transaction); say so if it does
        raise StoreError(f"run {run_id}: only trials {sorted(have)} of an unanswered commit are stored")
    return bool(have), None


def _copied(store: ExperienceStore, source_run_id: int, run_id: int, indices: Sequence[int], profile_set: str | None,
            profiles: ProfileTable | None, *_: Any) -> Resolution:
    """copy_trials is one transaction too: all of its trials are stored (and the profiles it
    learnt are the set's), or none."""
    have = store.done_trial_indices(run_id) & set(indices)
    if have and len(have) != len(set(indices)):
        raise StoreError(f"run {run_id}: only trials {sorted(have)} of an unanswered commit are stored")
    if not have:
        return False, None
    return True, store.load_profiles(profile_set) if profiles is not None and profile_set is not None else None


def _referenced(store: ExperienceStore, source_run_id: int, run_id: int, profile_set: str | None,
                profiles: ProfileTable | None, *_: Any) -> Resolution:
    """reference_trials is one transaction: the run reads the source's rows (the source's
    source, one hop), or holds copies of them (a set reset since them), or nothing was written."""
    try:
        reader, source = store.get_run(run_id), store.get_run(source_run_id)
    except StoreError:  # no such run: nothing was written (the call itself says why)
        return False, None
    referenced = reader.source_run_id is not None and reader.source_run_id == (source.source_run_id or source.id)
    if not referenced and not store.done_trial_indices(run_id):
        return False, None
    return True, store.load_profiles(profile_set) if profiles is not None and profile_set is not None else None


TRIAL_RESOLVERS: dict[str, Resolver] = {"save_trials": _trials_stored, "copy_trials": _copied,
                                        "reference_trials": _referenced}


class TrialRecords:
    """The store's methods for trials and samples (uses ``_read`` / ``_write`` and ``retry``)."""

    _read: Any
    _write: Any
    retry: Any
    stale_after_s: float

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
