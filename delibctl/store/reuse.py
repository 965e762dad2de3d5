"""A run's trials copied from another run of the store (issue 30: no work done twice).

A robustness variant's batch that its change cannot reach (experiments/reuse.py decides which)
takes the base study's stored trials instead of simulating them again: every column of each
trial and of its samples, in their order, under the variant's own run. The copy is what a
simulation of the same plan would have stored, so ``db fingerprint``, ``db check``, ``db merge``
and every query see an ordinary run.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import Connection, insert, select

from delibctl.store.bulk import SAMPLE_COLUMNS, insert_samples
from delibctl.store.errors import StoreError
from delibctl.store.models import Sample, Trial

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
