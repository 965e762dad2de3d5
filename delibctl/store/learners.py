"""The one-learner rule: a profile set has at most one live learning run.

Two learners of one set would each update the profiles they loaded and the last commit would
win, silently dropping the other's updates; a reset or an import of a set a live run learns
into would be undone, just as silently, by that run's next commit (it writes the whole set as
it has learnt it). So each is refused while a live run (status 'running', heard from within
``stale_after_s``) learns into the set.

The check and the write it guards must be one atomic step on any SQL database, so every write
transaction that checks first locks the set with :func:`lock_set`, then checks, then writes.
On SQLite the write transaction's ``BEGIN IMMEDIATE`` already serialises every writer
(SQLAlchemy emits no ``FOR UPDATE`` there: SQLite has no row locks). On PostgreSQL the
transaction takes an advisory lock on the set's name (``pg_advisory_xact_lock``), which a set
not created yet has too, and then locks the set's row ``FOR UPDATE``: a second transaction
checking the same set waits at the lock until the first has committed, and then (READ
COMMITTED: each statement sees what was committed before it) sees the first's run. Nothing
is created early, so the stores of the same work hold the same rows on either database.
"""

from __future__ import annotations

import hashlib

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from delibctl.store.errors import StoreError
from delibctl.store.models import ProfileSet, ProfileSnapshot, Run, Study
from delibctl.store.rows import LAST_HEARD, stale_cutoff, utc_now


def _set_lock_key(name: str) -> int:
    """The set's advisory-lock key: a signed 64-bit digest of its name, the same in every process."""
    return int.from_bytes(hashlib.blake2b(b"delibctl-set:" + name.encode(), digest_size=8).digest(), "big", signed=True)


def lock_set(s: Session, name: str) -> int | None:
    """Lock the set until the transaction ends (see above); its id, or None if there is no such set."""
    if s.get_bind().dialect.name == "postgresql":
        s.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _set_lock_key(name)})
    return s.scalar(select(ProfileSet.id).where(ProfileSet.name == name).with_for_update())


def live_learner(
    s: Session, profile_set: str, stale_after_s: float, run_id: int | None = None, batch: str | None = None
) -> tuple[str, float] | None:
    """(name, seconds since last heard from) of a live run learning into the set, if any,
    leaving out run ``run_id`` and the runs of ``batch``."""
    # Live: running, and heard from since the cutoff (the same test that marks runs stale).
    q = select(Run.name, LAST_HEARD).where(Run.profile_set == profile_set, Run.learn.is_(True),
                                           Run.status == "running", LAST_HEARD >= stale_cutoff(stale_after_s))
    if run_id is not None:
        q = q.where(Run.id != run_id)
    if batch is not None:
        ours = select(Study.id).where(Study.name == batch).scalar_subquery()
        q = q.where(func.coalesce(Run.study_id, -1) != func.coalesce(ours, -2))
    live = s.execute(q.order_by(Run.id).limit(1)).first()
    if live is None:
        return None
    return live[0], max((utc_now() - live[1]).total_seconds(), 0.0)


def refuse_second_learner(
    s: Session, profile_set: str, stale_after_s: float, *, run_id: int | None = None, batch: str | None = None
) -> None:
    """StoreError if a live run (other than ``run_id``, not of ``batch``) learns into the set."""
    live = live_learner(s, profile_set, stale_after_s, run_id, batch)
    if live is not None:
        raise StoreError(
            f"profile set {profile_set!r} is being learnt into by run {live[0]!r} (last heard from "
            f"{live[1]:.0f} s ago): wait for it, or learn into another set"
        )


def refuse_while_learnt(s: Session, profile_set: str, stale_after_s: float, action: str) -> None:
    """StoreError ("cannot <action> ...") if a live run learns into the set."""
    live = live_learner(s, profile_set, stale_after_s)
    if live is None:
        return
    run, age = live
    left = max(stale_after_s - age, 0.0)
    raise StoreError(
        f"cannot {action} profile set {profile_set!r}: run {run!r} is learning into it (last heard from "
        f"{age:.0f} s ago) and its next commit would undo the {action.split()[0]}; wait for it to finish, "
        f"or if its process died, retry in {left:.0f} s, when it counts as stale "
        f"(no heartbeat for {stale_after_s:g} s, $DELIBCTL_STALE_S)"
    )


def still_the_learner(s: Session, run_id: int, profile_set: str, stale_after_s: float) -> None:
    """After a loss, before a learning run writes its set again: had its heartbeat gone stale
    while the database could not be reached, another learner may have been let in; then this
    run stops, writing nothing (the set is the other's now). Locked as create_run locks, so
    either this commit renews the heartbeat first, or it sees the other run (learners.py)."""
    set_id = lock_set(s, profile_set)
    other = live_learner(s, profile_set, stale_after_s, run_id)
    if other is not None:
        raise StoreError(
            f"run {run_id} stops: while the database could not be reached, run {other[0]!r} started learning "
            f"into profile set {profile_set!r} (this run's heartbeat had gone stale); its last trials are not "
            "stored: resume it once that run is done")
    heard = s.scalar(select(LAST_HEARD).where(Run.id == run_id))
    restarted = None if set_id is None or heard is None else s.scalar(select(ProfileSnapshot.label).where(
        ProfileSnapshot.set_id == set_id, ProfileSnapshot.run_id.is_(None), ProfileSnapshot.trials_done < 0,
        ProfileSnapshot.created_at > heard).limit(1))
    if restarted is not None:  # a reset or an import (its start marker, rows.mark_start) meanwhile
        raise StoreError(
            f"run {run_id} stops: while the database could not be reached, profile set {profile_set!r} was "
            f"{'reset' if restarted == '(reset)' else 'imported into'} (this run's heartbeat had gone stale); "
            "storing its trials would undo that: resume it to learn from the set as it is now")
