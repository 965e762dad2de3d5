"""A researcher's bookkeeping of study rows (issue 28): rename, delete, archive, tags and a note.

Mixed into :class:`delibctl.store.sqlstore.Store`, whose sessions it uses; each method is one
transaction and refuses (StoreError, nothing written) what would break an invariant:

- a row that is part of another (a study's batch, a group's member, a sweep's point) is renamed,
  deleted and archived only with what it belongs to: its parent's plan names it;
- a row with parts is not renamed (its parts' names and its plan derive from its name);
- a row with a live run (running, heard from within ``stale_after_s``) is not renamed or deleted;
- the runs a profile set was learnt from are not deleted unless the set goes too
  (``with_profiles``), and a set is deleted only with every run that learnt into it, so
  ``db check``'s replay of every remaining set still holds;
- a name already taken is not given again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session

from delibctl.store.errors import StoreError
from delibctl.store.models import ProfileSet, ProfileSnapshot, Run, Study
from delibctl.store.records import tags_from_json, tags_to_json
from delibctl.store.reuse import materialise
from delibctl.store.rows import LAST_HEARD, stale_cutoff, utc_now

NOTE_MAX = 2000


def _row(s: Session, name: str) -> Any:
    row = s.execute(select(Study.id, Study.name, Study.parent_id).where(Study.name == name)).first()
    if row is None:
        raise StoreError(f"no batch or study named {name!r} in this store (see `delibctl studies list`)")
    return row


def _parent_name(s: Session, parent_id: int) -> str:
    return str(s.scalar(select(Study.name).where(Study.id == parent_id)))


def _refuse_part(s: Session, row: Any, action: str) -> None:
    if row.parent_id is not None:
        parent = _parent_name(s, row.parent_id)
        raise StoreError(f"{row.name!r} is part of {parent!r}: {action} {parent!r} instead (its plan names its parts)")


def _tree(s: Session, study_id: int) -> list[int]:
    """The row and every row below it by parent, parents first."""
    found, frontier = [study_id], [study_id]
    while frontier:
        frontier = list(s.scalars(select(Study.id).where(Study.parent_id.in_(frontier))))
        found += frontier
    return found


def _refuse_live(s: Session, study_ids: Sequence[int], action: str, stale_after_s: float) -> None:
    live = s.scalar(select(Run.name).where(Run.study_id.in_(study_ids), Run.status == "running",
                                           LAST_HEARD >= stale_cutoff(stale_after_s)).limit(1))
    if live is not None:
        raise StoreError(f"cannot {action} it: run {live!r} is running (stop it first, or wait for it to finish)")


class Bookkeeping:
    """Methods of the store for renaming, deleting, archiving, tagging and noting study rows."""

    _read: Any
    _write: Any
    stale_after_s: float

    def rename_study(self, name: str, new: str) -> None:
        """Rename the row and its runs (``name`` and ``name/...``) and their snapshots' labels."""
        if not new or len(new) > 200:
            raise StoreError("a new name must be 1 to 200 characters")
        with self._write() as s:
            row = _row(s, name)
            _refuse_part(s, row, "rename")
            if s.scalar(select(Study.id).where(Study.parent_id == row.id).limit(1)) is not None:
                raise StoreError(f"{name!r} has parts whose names derive from its name: it cannot be renamed")
            if s.scalar(select(Study.id).where(Study.name == new)) is not None:
                raise StoreError(f"a batch or study named {new!r} already exists")
            _refuse_live(s, [row.id], "rename", self.stale_after_s)
            runs = s.execute(select(Run.id, Run.name).where(Run.study_id == row.id)).all()
            renamed = {rid: new + old[len(name):] if old == name or old.startswith(name + "/") else old
                       for rid, old in runs}
            taken = s.scalar(select(Run.name).where(Run.name.in_(list(renamed.values())),
                                                    Run.study_id != row.id).limit(1))
            if taken is not None:
                raise StoreError(f"a run named {taken!r} already exists (in another batch)")
            for rid, old in runs:
                s.execute(update(Run).where(Run.id == rid).values(name=renamed[rid], updated_at=utc_now()))
                for sid, label in s.execute(select(ProfileSnapshot.id, ProfileSnapshot.label)
                                            .where(ProfileSnapshot.run_id == rid)).all():
                    if label.startswith(old + "@"):
                        s.execute(update(ProfileSnapshot).where(ProfileSnapshot.id == sid)
                                  .values(label=renamed[rid] + label[len(old):]))
            s.execute(update(Study).where(Study.id == row.id).values(name=new, updated_at=utc_now()))

    def delete_studies(self, names: Sequence[str], *, with_profiles: bool = False) -> dict[str, list[str]]:
        """Delete the rows, every row below them, their runs with their trials and samples, and
        (``with_profiles``) the profile sets their runs learnt into; returns what was deleted
        ({"studies": ..., "runs": ..., "profile_sets": ...}, and "materialised": the runs kept that
        read a deleted run's trials, which now hold copies of them: store/reuse.py)."""
        with self._write() as s:
            ids: list[int] = []
            for name in dict.fromkeys(names):
                row = _row(s, name)
                if row.parent_id is not None and row.parent_id not in ids:
                    parent = _parent_name(s, row.parent_id)
                    if parent not in names:
                        _refuse_part(s, row, "delete")
                ids += [i for i in _tree(s, row.id) if i not in ids]
            _refuse_live(s, ids, "delete", self.stale_after_s)
            runs = s.execute(select(Run.id, Run.name, Run.learn, Run.profile_set).where(Run.study_id.in_(ids))).all()
            run_ids = [r.id for r in runs]
            learnt = sorted({r.profile_set for r in runs if r.learn and r.profile_set is not None})
            sets = sorted(s.scalars(select(ProfileSet.name).where(ProfileSet.name.in_(learnt))))
            if sets and not with_profiles:
                raise StoreError(f"profile set {sets[0]!r} was learnt from these runs: deleting them would leave it "
                                 "unexplained (`db check`); pass --with-profiles to delete the set(s) too: "
                                 + ", ".join(sets))
            other = s.execute(select(Run.name, Run.profile_set).where(
                Run.learn.is_(True), Run.profile_set.in_(sets), Run.id.not_in(run_ids)).limit(1)).first()
            if other is not None:
                raise StoreError(f"profile set {other.profile_set!r} was also learnt by run {other.name!r}: "
                                 "delete its batch too, or keep the set")
            gone = {"studies": [str(n) for n in s.scalars(select(Study.name).where(Study.id.in_(ids)))],
                    "runs": sorted(r.name for r in runs), "profile_sets": sets}
            # A run kept that reads a deleted run's trials gets them copied under it first (revision 0011).
            kept = materialise(s.connection(), run_ids)
            if kept:
                gone["materialised"] = sorted(s.scalars(select(Run.name).where(Run.id.in_(kept))))
            s.execute(delete(ProfileSnapshot).where(ProfileSnapshot.run_id.in_(run_ids)))
            s.execute(delete(ProfileSet).where(ProfileSet.name.in_(sets)))  # entries, snapshots cascade
            s.execute(delete(Run).where(Run.id.in_(run_ids)))  # trials and samples cascade
            for study_id in reversed(ids):  # parts before what they belong to (no ON DELETE)
                s.execute(delete(Study).where(Study.id == study_id))
            return gone

    def archive_study(self, name: str, archived: bool = True) -> None:
        """Hide the row from the default lists (``archived`` False: show it again)."""
        with self._write() as s:
            row = _row(s, name)
            _refuse_part(s, row, "archive")
            s.execute(update(Study).where(Study.id == row.id).values(archived_at=utc_now() if archived else None))

    def tag_study(self, name: str, add: Mapping[str, str | None] = {}, remove: Sequence[str] = ()) -> None:
        """Set the tags ``add`` (key -> value, None for a word) and drop the keys ``remove``;
        StoreError for a key to remove that the row does not have."""
        with self._write() as s:
            row = _row(s, name)
            tags = dict(tags_from_json(s.scalar(select(Study.tags_json).where(Study.id == row.id))))
            missing = [k for k in remove if k not in tags]
            if missing:
                raise StoreError(f"{name!r} has no tag {missing[0]!r}")
            for key in remove:
                del tags[key]
            tags.update(add)
            s.execute(update(Study).where(Study.id == row.id).values(tags_json=tags_to_json(tags)))

    def note_study(self, name: str, note: str | None) -> None:
        """Set the row's note (None or empty: remove it)."""
        if note is not None and len(note) > NOTE_MAX:
            raise StoreError(f"a note is at most {NOTE_MAX} characters, got {len(note)}")
        with self._write() as s:
            row = _row(s, name)
            s.execute(update(Study).where(Study.id == row.id).values(note=note or None))
