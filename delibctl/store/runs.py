"""Runs: recording one, its status and heartbeat, the one-learner rule at its start and resume,
listing runs with their trial counts, and marking a killed process's runs interrupted.

Mixed into :class:`delibctl.store.sqlstore.Store`, whose sessions (``_read``, ``_write``) it uses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from sqlalchemy import case, func, select, update
from sqlalchemy.orm import Session

from delibctl.store.errors import StoreError
from delibctl.store.learners import lock_set, refuse_second_learner, refuse_while_learnt
from delibctl.store.models import RUN_STATUSES, Run, Study, Trial
from delibctl.store.records import RunInfo
from delibctl.store.retry import Resolution, Resolver
from delibctl.store.reuse import ROWS_OF, reading, row_owners
from delibctl.store.rows import (
    INT64,
    LAST_HEARD,
    config_to_json,
    fit_int64,
    id_named,
    owning_study_id,
    run_info,
    stale_cutoff,
    utc_now,
)
from delibctl.store.statuses import orphaned_running, settle_runs
from delibctl.version import __version__

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


def _run_stored(store: ExperienceStore, *_: Any, name: str, **__: Any) -> Resolution:
    """create_run (and create_study) refuse a name that exists: after an unanswered commit, a
    row of that name is the one the commit wrote (its first attempt had found no such row)."""
    found = store.find_run(name)
    return found is not None, None if found is None else found.id


# After a commit without an answer (store/retry.py): how to tell whether it was stored.
RUN_RESOLVERS: dict[str, Resolver] = {"create_run": _run_stored}


class RunRecords:
    """The store's methods for runs (uses ``_read`` / ``_write`` sessions)."""

    _read: Any
    _write: Any
    stale_after_s: float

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
            if id_named(s, Run, name) is not None:
                raise StoreError(f"a run named {name!r} already exists (choose another name)")
            study_id = owning_study_id(s, study, f"no study named {study!r}")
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


def _with_parts(s: Session, name: str) -> list[int]:
    """The ids of the study row ``name`` and of every row below it by parent (revision 0008)."""
    found = list(s.scalars(select(Study.id).where(Study.name == name)))
    frontier = found
    while frontier:  # a few levels at most: group -> study -> batch
        frontier = list(s.scalars(select(Study.id).where(Study.parent_id.in_(frontier))))
        found += frontier
    return found
