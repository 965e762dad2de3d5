"""A run's trials read from another run of the store (issue 30: no work done twice).

A robustness variant's batch that its change cannot reach (experiments/reuse.py decides which)
takes the base study's stored trials instead of simulating them again. Since revision 0011 the
variant's run holds no trial rows of its own: ``runs.source_run_id`` names the run whose rows it
reads (:func:`reference`). This module is the one seam every reader goes through: :data:`ROWS_OF`
(in SQL: the run whose trial rows a run reads) and :func:`reading` (the join of a query's runs
to those rows), so ``db fingerprint``, ``db check``, the summaries, exports and ``runs list``
see the variant's run as if its rows were copied under it. :func:`copy_trials` (the copy of
before, still used to finish a run that has some trials of its own, and by
:func:`materialise`) writes the rows under the run instead.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

from sqlalchemy import ColumnElement, Connection, and_, func, insert, select, update
from sqlalchemy.orm import Session

from delibctl.coordination.profiles import ProfileTable
from delibctl.store.bulk import SAMPLE_COLUMNS, insert_samples
from delibctl.store.errors import StoreError
from delibctl.store.models import ProfileSnapshot, Run, Sample, SnapshotEntry, Trial
from delibctl.store.rows import ensure_set, profile_table_rows, replace_entries, utc_now

# The run whose trial rows a run reads: its source's, or (NULL source) its own.
ROWS_OF: ColumnElement[int] = func.coalesce(Run.source_run_id, Run.id)


def row_owners(conn: Any, run_ids: Collection[int]) -> dict[int, int]:
    """Run id -> the id of the run whose trial rows it reads (itself unless it references one);
    runs that do not exist are left out. ``conn``: a connection or session."""
    ids = list(set(run_ids))
    out: dict[int, int] = {}
    for k in range(0, len(ids), 500):  # IN lists of bounded length
        out.update({r: o for r, o in conn.execute(select(Run.id, ROWS_OF).where(Run.id.in_(ids[k:k + 500])))})
    return out


def reading(conn: Any, run_ids: Collection[int]) -> ColumnElement[bool]:
    """The join condition of ``runs`` (those of ``run_ids``) to the trials each reads: a query
    ``select(Run.id, Trial...).join(Run, reading(s, ids))`` gives each run's trials under its
    own id, a source's rows once per run reading them. Filters on the trials' run ids too, so
    PostgreSQL reads only those rows through the (run_id, trial_index) index (queries.py)."""
    owners = sorted(set(row_owners(conn, run_ids).values()))
    return and_(Trial.run_id == ROWS_OF, Run.id.in_(list(run_ids)), Trial.run_id.in_(owners))


def reference(conn: Connection, source_run_id: int, run_id: int, *, copy: bool = False) -> int:
    """Make run ``run_id`` read the trial rows of ``source_run_id`` (or of the run that one
    reads: one hop); with ``copy``, store copies of them under it instead (:func:`copy_trials`).
    The id of the run whose rows it took. StoreError, nothing written: the run has trials of its
    own or reads another run already, or the source is not completed with all its planned trials
    stored."""
    owner = row_owners(conn, [source_run_id]).get(source_run_id)
    if owner is None:
        raise StoreError(f"no run with id {source_run_id} to read trials from")
    status, planned = conn.execute(select(Run.status, Run.trials_planned).where(Run.id == owner)).one()
    have = conn.scalar(select(func.count(Trial.id)).where(Trial.run_id == owner)) or 0
    if status != "completed" or have != planned:
        raise StoreError(f"run {owner} is {status} with {have} of its {planned} trials: only a completed run's "
                         "trials are read by another run")
    if owner == run_id or conn.scalar(select(Run.source_run_id).where(Run.id == run_id)) is not None:
        raise StoreError(f"run {run_id} reads the trials of another run already")
    if conn.scalar(select(func.count(Trial.id)).where(Trial.run_id == run_id)):
        raise StoreError(f"run {run_id} has trials of its own; refusing to read another run's")
    if copy:
        copy_trials(conn, owner, run_id, list(conn.scalars(select(Trial.trial_index).where(Trial.run_id == owner))))
    else:
        conn.execute(update(Run).where(Run.id == run_id).values(source_run_id=owner))
    return owner


def _before_last_start(conn: Connection, set_id: int, source_run_id: int) -> bool:
    """Whether the source's samples are stored before the set's last start afresh (a ``profiles
    reset`` or import: its marker's watermark). `db check` replays a set from the samples after
    it, so a run learning them into the set must store them anew, not read them."""
    marker = conn.scalar(select(ProfileSnapshot.trials_done).where(
        ProfileSnapshot.set_id == set_id, ProfileSnapshot.trials_done < 0).order_by(ProfileSnapshot.id.desc()).limit(1))
    if marker is None:
        return False
    first = conn.scalar(select(func.min(Sample.id)).join(Trial, Trial.id == Sample.trial_id)
                        .where(Trial.run_id == ROWS_OF, Run.id == source_run_id))
    return first is not None and first <= -1 - marker


def source_samples(conn: Connection, owner: int) -> list[tuple[int, list[tuple[int, str, float, float]]]]:
    """(trial index, its samples' (class, process, budget, error) in stored order) of each trial
    of run ``owner``, in trial order: what a run reading its rows learnt from them, in order."""
    rows = conn.execute(select(Trial.trial_index, Sample.problem_class, Sample.process, Sample.budget_ms,
                               Sample.error).join(Trial, Trial.id == Sample.trial_id)
                        .where(Trial.run_id == owner).order_by(Trial.trial_index, Sample.id)).all()
    out: list[tuple[int, list[tuple[int, str, float, float]]]] = []
    for index, *sample in rows:
        if not out or out[-1][0] != index:
            out.append((index, []))
        out[-1][1].append(tuple(sample))  # type: ignore[arg-type]
    return out


def reference_run(s: Session, source_run_id: int, run_id: int, learning: tuple[str, ProfileTable, float] | None,
                  snapshots: Sequence[tuple[str, int]]) -> ProfileTable | None:
    """:func:`reference`, and with ``learning`` (set name, its profiles before the run, alpha)
    the source's samples learnt trial by trial, a snapshot ``(label, trials done)`` taken of the
    set at each of ``snapshots``, and the result stored as the set's rows and returned: what
    copying the trials (at those checkpoints) and learning them stored. One transaction (the
    caller's)."""
    conn = s.connection()
    if learning is None:
        reference(conn, source_run_id, run_id)
        return None
    name, profiles, alpha = learning
    set_id = ensure_set(s, name, alpha)
    # Samples from before the set's last reset are copied (new ids after its marker), not read.
    owner = reference(conn, source_run_id, run_id, copy=_before_last_start(conn, set_id, source_run_id))
    table, at = profiles.copy(), {done: label for label, done in snapshots}
    for done, (_, samples) in enumerate(source_samples(conn, owner), start=1):
        table.learn_all(samples, alpha)
        if done in at:
            snap = conn.scalars(insert(ProfileSnapshot).returning(ProfileSnapshot.id), [{
                "set_id": set_id, "run_id": run_id, "label": at[done], "trials_done": done,
                "created_at": utc_now()}]).one()
            rows = profile_table_rows(table)
            if rows:
                conn.execute(insert(SnapshotEntry), [{"snapshot_id": snap, **r} for r in rows])
    replace_entries(s, set_id, profile_table_rows(table))
    return table


def reference_problems(conn: Any) -> list[str]:
    """What ``db check`` says of the references (revision 0011): a run reading another's rows
    must hold none of its own, and read a completed run that reads its own (one hop), with as
    many trials as it plans."""
    src = Run.__table__.alias("src")
    rows = conn.execute(
        select(Run.name, Run.trials_planned, src.c.name, src.c.status, src.c.source_run_id, src.c.trials_planned,
               select(func.count(Trial.id)).where(Trial.run_id == Run.id).scalar_subquery())
        .join(src, src.c.id == Run.source_run_id).order_by(Run.id)).all()
    out = []
    for name, planned, source, status, chained, source_planned, own in rows:
        if own:
            out.append(f"run {name!r}: reads the trials of run {source!r} but has {own} of its own")
        if chained is not None:
            out.append(f"run {name!r}: reads run {source!r}, which reads another run's trials (one hop only)")
        if status != "completed" or source_planned != planned:
            out.append(f"run {name!r}: reads run {source!r}, {status} with {source_planned} planned trials "
                       f"(a completed run of {planned} only)")
    return out


def materialised_rows(s: Session, runs: list[dict[str, Any]], trials: list[dict[str, Any]],
                      samples: list[dict[str, Any]]) -> None:
    """``db merge``'s rows of a store (merge.read_content: every column, by id) as if each run
    reading another's trials held copies of them: appended to ``trials`` and ``samples`` under new
    ids above every stored one (ascending, in reading run, trial and sample order, as the merge
    needs), and the run's reference dropped. The merged target holds them as the run's own rows,
    whether or not its source is merged beside it: what is merged is results, not layout."""
    readers = [r for r in runs if r.get("source_run_id") is not None]
    if not readers:
        return
    tr_t, sa_t = Trial.__table__, Sample.__table__
    next_trial = (s.scalar(select(func.max(tr_t.c.id))) or 0) + 1
    next_sample = (s.scalar(select(func.max(sa_t.c.id))) or 0) + 1
    for run in readers:
        source, run["source_run_id"] = run["source_run_id"], None
        rows = [dict(r) for r in s.execute(select(tr_t).where(tr_t.c.run_id == source)
                                           .order_by(tr_t.c.trial_index)).mappings()]
        renamed = {}
        for r in rows:
            renamed[r["id"]] = next_trial
            trials.append({**r, "id": next_trial, "run_id": run["id"]})
            next_trial += 1
        of_trial: dict[int, list[dict[str, Any]]] = {}
        for m in s.execute(select(sa_t).join(tr_t, tr_t.c.id == sa_t.c.trial_id).where(tr_t.c.run_id == source)
                           .order_by(sa_t.c.id)).mappings():
            of_trial.setdefault(m["trial_id"], []).append(dict(m))
        for old, new in renamed.items():
            for x in of_trial.get(old, []):
                samples.append({**x, "id": next_sample, "trial_id": new})
                next_sample += 1


def materialise(conn: Connection, leaving: Collection[int]) -> list[int]:
    """Before runs ``leaving`` are deleted: every other run that reads one of them gets the rows
    copied under it (:func:`copy_trials`) and reads its own from then on. Their ids."""
    ids = list(leaving)
    readers: list[tuple[int, int]] = []
    for k in range(0, len(ids), 500):
        readers += [(r, src) for r, src in conn.execute(
            select(Run.id, Run.source_run_id).where(Run.source_run_id.in_(ids[k:k + 500]))) if src is not None]
    gone = set(ids)
    kept = sorted((r, src) for r, src in readers if r not in gone)
    for run_id, source in kept:
        indices = list(conn.scalars(select(Trial.trial_index).where(Trial.run_id == source)))
        conn.execute(update(Run).where(Run.id == run_id).values(source_run_id=None))
        copy_trials(conn, source, run_id, indices)
    return [r for r, _ in kept]


_TRIAL_COLUMNS = ("trial_index", "seed", "outcome", "duration_s", "steps", "extra_steps", "modelled_ms", "cycles",
                  "touched", "goal_bound", "reachable")


def copy_trials(conn: Connection, source_run_id: int, run_id: int,
                indices: Sequence[int]) -> list[tuple[int, str, float, float]]:
    """Trials ``indices`` of run ``source_run_id``, with their samples, as rows of run ``run_id``:
    (class, process, budget, error) of the samples copied, in their stored order (what a run
    that learns learnt from them). StoreError: the source lacks one of them, or the target has
    one already."""
    wanted = sorted(set(indices))
    if not wanted:
        return []
    stored = sorted(conn.scalars(select(Trial.trial_index).where(Trial.run_id == run_id,
                                                                 Trial.trial_index.in_(wanted))))
    if stored:
        raise StoreError(f"run {run_id} already has trial {', '.join(map(str, stored))} stored; "
                         "refusing to store it twice")
    columns = [getattr(Trial, c) for c in _TRIAL_COLUMNS]
    source = conn.execute(select(Trial.id, *columns).where(Trial.run_id == source_run_id,
                                                           Trial.trial_index.in_(wanted))
                          .order_by(Trial.trial_index)).all()
    if len(source) != len(wanted):
        missing = sorted(set(wanted) - {r[1] for r in source})
        raise StoreError(f"run {source_run_id} has no trial {', '.join(map(str, missing))} to copy")
    new_ids = list(conn.scalars(
        insert(Trial).returning(Trial.id, sort_by_parameter_order=True),
        [{"run_id": run_id, **dict(zip(_TRIAL_COLUMNS, r[1:]))} for r in source]))
    renamed = {old: new for old, new in zip((r[0] for r in source), new_ids)}
    sample_columns = [getattr(Sample, c) for c in SAMPLE_COLUMNS[1:]]
    rows = conn.execute(select(Sample.trial_id, *sample_columns).where(Sample.trial_id.in_(list(renamed)))
                        .order_by(Sample.trial_id, Sample.id)).all()
    # In the source's trial order, each trial's samples in their stored order.
    by_trial: dict[int, list[tuple[Any, ...]]] = {}
    for r in rows:
        by_trial.setdefault(r[0], []).append((renamed[r[0]], *r[1:]))
    ordered = [row for old in renamed for row in by_trial.get(old, [])]
    if ordered:
        insert_samples(conn, ordered)
    at = {c: k for k, c in enumerate(SAMPLE_COLUMNS)}
    return [(r[at["problem_class"]], r[at["process"]], r[at["budget_ms"]], r[at["error"]]) for r in ordered]
