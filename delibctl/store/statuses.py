"""A study row's status follows its parts' (issue 28): true the moment a run's status changes.

A batch is ``running`` while one of its runs is, ``failed`` once one failed and none runs,
``interrupted`` once one was interrupted and none runs or failed; the same rule, one level up,
gives a study's, a group's or a sweep's status from its parts' (runs and rows whose parent it
is). When every part is completed the row keeps what it has: only what ran the row knows that
no part is still to come, and it says ``completed`` itself (``set_study_status``). Every write
that changes a run's status settles its batch and the rows above it in the same transaction.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from delibctl.store.models import Run, Study
from delibctl.store.rows import utc_now

# The first status any part has, in this order, is the row's (none of them: the row keeps its own).
_PRECEDENCE = ("running", "failed", "interrupted")


def derived_status(parts: Iterable[str]) -> str | None:
    """The status a row's parts give it; None when they give none (all completed, or no part)."""
    have = set(parts)
    return next((status for status in _PRECEDENCE if status in have), None)


def _settle(s: Session, study_id: int | None, now: datetime) -> None:
    """Settle the row ``study_id`` from its parts, then the rows above it."""
    seen: set[int] = set()
    while study_id is not None and study_id not in seen:
        seen.add(study_id)
        parts = list(s.scalars(select(Run.status).where(Run.study_id == study_id)))
        parts += s.scalars(select(Study.status).where(Study.parent_id == study_id))
        status = derived_status(parts)
        row = s.execute(select(Study.status, Study.parent_id).where(Study.id == study_id)).first()
        if row is None:
            return
        if status is not None and status != row.status:
            s.execute(update(Study).where(Study.id == study_id).values(status=status, updated_at=now))
        study_id = row.parent_id


def settle_parents(s: Session, study_id: int) -> None:
    """After the row's own status was set: settle the rows above it."""
    _settle(s, s.scalar(select(Study.parent_id).where(Study.id == study_id)), utc_now())


def settle_runs(s: Session, run_ids: Iterable[int]) -> None:
    """After these runs' statuses changed: settle their batches and the rows above them."""
    ids = list(run_ids)
    if not ids:
        return
    now = utc_now()
    for study_id in sorted({i for i in s.scalars(select(Run.study_id).where(Run.id.in_(ids))) if i is not None}):
        _settle(s, study_id, now)


def orphaned_running(s: Session) -> list[tuple[int, str, datetime]]:
    """(id, name, last update) of the rows marked running with no running run in them or in any
    of their parts: what a process killed between two runs leaves, or a store written before
    revision 0009 (``mark_stale_runs`` makes them interrupted once old enough; ``db check`` notes them)."""
    rows = s.execute(select(Study.id, Study.name, Study.status, Study.parent_id, Study.updated_at)).all()
    live = {sid for sid in s.scalars(select(Run.study_id).where(Run.status == "running")) if sid is not None}
    parent = {r.id: r.parent_id for r in rows}
    alive: set[int] = set()
    for start in live:  # a running run keeps its batch and every row above it alive
        sid: int | None = start
        while sid is not None and sid not in alive:
            alive.add(sid)
            sid = parent.get(sid)
    # Last heard of: the row's own update or its latest part's (a part just completed, the next
    # about to start, is a live process between two parts).
    last = {r.id: r.updated_at for r in rows}
    parts = [(r.parent_id, r.updated_at) for r in rows]
    parts += s.execute(select(Run.study_id, func.max(Run.updated_at)).group_by(Run.study_id)).all()
    for sid, t in parts:
        if sid in last and t is not None and t > last[sid]:
            last[sid] = t
    return [(r.id, r.name, last[r.id]) for r in rows if r.status == "running" and r.id not in alive]
