"""Studies (named batches of runs) and the aggregate queries reports need.

Kept apart from the core storage so the schema's basic operations stay small; mixed into
:class:`delibctl.store.sqlstore.Store`, whose sessions it uses. Aggregation happens in SQL.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import case, func, select, text, update
from sqlalchemy.orm import Session, aliased

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.store.errors import StoreError
from delibctl.store.models import ProfileSet, ProfileSnapshot, Run, Sample, SnapshotEntry, Study, Trial
from delibctl.store.records import RunInfo, StudyInfo, tags_from_json
from delibctl.store.reuse import reading
from delibctl.store.rows import utc_now
from delibctl.store.statuses import settle_parents


def _batch_run_ids(s: Session, study: str) -> list[int]:
    """The ids of a batch's runs, for the queries over its trials and samples to filter on.

    Given the ids, PostgreSQL plans from each run's own trial count and reads only the batch's
    rows through the (run_id, trial_index) index; joined to the batch's name it plans from the
    average run instead, and with one big batch elsewhere in the store walks every trial
    (issue 15, benchmarks/run.py "scale": 0.2 s a query at 10^7 samples). SQLite reads the same
    rows either way.
    """
    return list(s.scalars(select(Run.id).join(Study, Study.id == Run.study_id).where(Study.name == study)))


_PARENT = aliased(Study)
# A study row with its parent's name: what StudyInfo holds.
_STUDY_INFO = select(Study.id, Study.name, Study.config_json, Study.seed, Study.status, Study.created_at, Study.kind,
                     _PARENT.name, Study.tags_json, Study.note, Study.archived_at
                     ).outerjoin(_PARENT, _PARENT.id == Study.parent_id)


def _info(row: Any) -> StudyInfo:
    return StudyInfo(row[0], row[1], row[2], row[3], row[4], row[5], kind=row[6], parent=row[7],
                     tags=tags_from_json(row[8]), note=row[9], archived_at=row[10])


class StudyQueries:
    """Methods of the store for studies and reports (uses ``_read`` / ``_write`` sessions)."""

    _read: Any
    _write: Any

    def find_study(self, name: str) -> StudyInfo | None:
        with self._read() as s:
            row = s.execute(_STUDY_INFO.where(Study.name == name)).first()
            return None if row is None else _info(row)

    def get_study(self, name: str) -> StudyInfo:
        info = self.find_study(name)
        if info is None:
            raise StoreError(f"no batch or study named {name!r} in this store")
        return info

    def set_study_status(self, name: str, status: str) -> None:
        with self._write() as s:
            study_id = s.scalar(select(Study.id).where(Study.name == name))
            if study_id is not None:
                s.execute(update(Study).where(Study.id == study_id).values(status=status, updated_at=utc_now()))
                settle_parents(s, study_id)

    def list_studies(self, *, kind: str | None = None, parent: str | None = None,
                     top: bool = False) -> list[StudyInfo]:
        """The store's study rows (batches, studies, groups, ...), oldest first: those of ``kind``,
        those whose recorded parent is ``parent``, or with ``top`` those that belong to none."""
        query = _STUDY_INFO
        if kind is not None:
            query = query.where(Study.kind == kind)
        if parent is not None:
            query = query.where(_PARENT.name == parent)
        if top:
            query = query.where(Study.parent_id.is_(None))
        with self._read() as s:
            return [_info(r) for r in s.execute(query.order_by(Study.id))]

    def find_run(self, name: str) -> RunInfo | None:
        with self._read() as s:
            run_id = s.scalar(select(Run.id).where(Run.name == name))
        return None if run_id is None else self.get_run(run_id)  # type: ignore[attr-defined]

    def has_snapshot(self, run_id: int, trials_done: int) -> bool:
        with self._read() as s:
            return (
                s.scalar(
                    select(func.count(ProfileSnapshot.id)).where(
                        ProfileSnapshot.run_id == run_id, ProfileSnapshot.trials_done == trials_done
                    )
                )
                or 0
            ) > 0

    def batch_summary(self, study: str) -> dict[str, Any]:
        """Per run of the batch: trials, interceptions, goals and modelled time (SQL aggregates)."""
        with self._read() as s:
            ids = _batch_run_ids(s, study)
            rows = s.execute(
                select(
                    Run.name, Run.selector, Run.status,
                    func.count(Trial.id),
                    func.coalesce(func.sum(case((Trial.outcome == "intercepted", 1), else_=0)), 0),
                    func.coalesce(func.sum(case((Trial.outcome == "goal", 1), else_=0)), 0),
                    func.coalesce(func.sum(Trial.modelled_ms), 0.0),
                    func.coalesce(func.sum(Trial.steps + Trial.extra_steps), 0),
                )
                .outerjoin(Trial, reading(s, ids))  # a run reading another's trials counts them
                .where(Run.id.in_(ids))
                .group_by(Run.id)
                .order_by(Run.id)
            ).all()
        runs = [
            {"name": n, "selector": sel, "status": st, "trials": t, "intercepted": i, "goals": g,
             "modelled_ms": float(ms), "physics_steps": int(steps)}
            for n, sel, st, t, i, g, ms, steps in rows
        ]
        return {"batch": study, "runs": runs}

    def trial_rows(self, study: str) -> list[tuple[int, int, int, str, float, bool | None, bool | None, bool | None]]:
        """(run index, trial index, seed, outcome, modelled ms, touched, goal bound, reachable) of
        every trial of a batch; the last three are None for trials stored before revision 0004.

        Read as Core rows, not through the ORM (a report reads ~26,000 rows at the paper's size,
        and the ORM's row processing was half of it)."""
        with self._read() as s:
            rows = s.connection().execute(  # Core rows: no ORM processing
                select(Run.run_index, Trial.trial_index, Trial.seed, Trial.outcome, Trial.modelled_ms,
                       Trial.touched, Trial.goal_bound, Trial.reachable)
                .select_from(Trial)
                .join(Run, reading(s, _batch_run_ids(s, study)))
                .order_by(Run.run_index, Trial.trial_index)
            ).all()
        return [tuple(r) for r in rows]  # type: ignore[misc]

    def train_samples(self, study: str) -> list[tuple[int, int, str, float, float]]:
        """(trial index, class, process, budget, error) of a training batch, in learning order."""
        with self._read() as s:
            rows = s.execute(
                select(Trial.trial_index, Sample.problem_class, Sample.process, Sample.budget_ms, Sample.error)
                .join(Trial, Trial.id == Sample.trial_id)
                .join(Run, reading(s, _batch_run_ids(s, study)))
                .order_by(Sample.id)
            ).all()
        return [tuple(r) for r in rows]  # type: ignore[misc]

    def snapshot_map(self, profile_set: str) -> dict[tuple[str, int], ProfileTable]:
        """(training run's process, trials done) -> the set's profiles at that checkpoint."""
        with self._read() as s:
            rows = s.execute(
                select(Run.process, ProfileSnapshot.trials_done, SnapshotEntry.problem_class, SnapshotEntry.process,
                       SnapshotEntry.budget_ms, SnapshotEntry.q, SnapshotEntry.count)
                .join(ProfileSnapshot, ProfileSnapshot.id == SnapshotEntry.snapshot_id)
                .join(ProfileSet, ProfileSet.id == ProfileSnapshot.set_id)
                .join(Run, Run.id == ProfileSnapshot.run_id)
                .where(ProfileSet.name == profile_set)
            ).all()
        tables: dict[tuple[str, int], dict[tuple[int, str, float], ProcessProfile]] = {}
        for rp, done, c, d, t, q, n in rows:
            tables.setdefault((rp, done), {})[(c, d, t)] = ProcessProfile(q, n)
        return {k: ProfileTable(v) for k, v in tables.items()}

    def choice_counts(self, study: str) -> list[tuple[int, str, float, int]]:
        """How often each (class, process, budget) acted in a batch's runs."""
        with self._read() as s:
            rows = s.execute(
                select(Sample.problem_class, Sample.process, Sample.budget_ms, func.count(Sample.id))
                .join(Trial, Trial.id == Sample.trial_id)
                .join(Run, reading(s, _batch_run_ids(s, study)))
                .where(Sample.acted.is_(True))
                .group_by(Sample.problem_class, Sample.process, Sample.budget_ms)
            ).all()
        return [tuple(r) for r in rows]  # type: ignore[misc]

    def stored_results(self) -> dict[str, list[tuple[Any, ...]]]:
        """Every result row by table, as :mod:`delibctl.store.fingerprint` defines them."""
        from delibctl.store.fingerprint import canonical, result_queries

        with self._read() as s:
            queries = result_queries(s.get_bind().dialect.name)
            return {name: [tuple(map(canonical, r)) for r in s.execute(text(sql))] for name, sql in queries.items()}
