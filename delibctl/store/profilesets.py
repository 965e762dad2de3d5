"""What is learnt: profile sets (entries, snapshots, start markers) and knowledge bases.

Kept apart from the runs and trials; mixed into :class:`delibctl.store.sqlstore.Store`, whose
sessions it uses (as :class:`delibctl.store.queries.StudyQueries` is).
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import delete, func, insert, select, update
from sqlalchemy import exc as sa_exc

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.coordination.provenance import Provenance
from delibctl.deliberation.knowledge import Knowledge
from delibctl.store.errors import StoreError
from delibctl.store.learners import lock_set, refuse_while_learnt
from delibctl.store.models import KnowledgeRow, Profile, ProfileSet, ProfileSnapshot, SnapshotEntry, table_of
from delibctl.store.rows import (
    ensure_set_with,
    fit_int64,
    mark_start,
    profile_set_id,
    profile_table_rows,
    replace_entries,
    stored_provenance,
    utc_now,
)


class ProfileSets:
    """Methods of the store for profile sets and knowledge (uses ``_read`` / ``_write`` sessions)."""

    _read: Any
    _write: Any
    stale_after_s: float

    # ----------------------------------------------------------------- profiles

    def ensure_profile_set(self, name: str, provenance: Provenance | None = None, *, learning: bool = False) -> int:
        """The set's id, creating it (recording ``provenance``) if it does not exist yet;
        refused (StoreError) if the set was learnt under something this use cannot accept."""
        with self._write() as s:
            return ensure_set_with(s, name, provenance or Provenance(), learning=learning)

    def profile_provenance(self, name: str) -> Provenance:
        with self._read() as s:
            row = s.execute(
                select(ProfileSet.layout_json, ProfileSet.knowledge_digest, ProfileSet.alpha).where(
                    ProfileSet.id == profile_set_id(s, name)
                )
            ).one()
        return stored_provenance(*row)

    def profile_set_names(self) -> list[tuple[str, int, int]]:
        """(name, entries, samples learnt) of every profile set, by name."""
        q = (
            select(ProfileSet.name, func.count(Profile.id), func.coalesce(func.sum(Profile.count), 0))
            .outerjoin(Profile, Profile.set_id == ProfileSet.id)
            .group_by(ProfileSet.id)
            .order_by(ProfileSet.name)
        )
        with self._read() as s:
            return [(n, int(e), int(c)) for n, e, c in s.execute(q)]

    def require_profile_set(self, name: str) -> None:
        """Refuse (StoreError, naming the sets there are) a set this store does not have."""
        with self._read() as s:
            profile_set_id(s, name)

    def load_profiles(self, name: str) -> ProfileTable:
        with self._read() as s:
            set_id = profile_set_id(s, name)
            rows = s.execute(
                select(
                    Profile.problem_class, Profile.process, Profile.budget_ms, Profile.q, Profile.count
                ).where(Profile.set_id == set_id)
            )
            return ProfileTable({(c, d, t): ProcessProfile(q, n) for c, d, t, q, n in rows})

    def reset_profiles(self, name: str) -> None:
        """Forget what the set has learnt (entries and snapshots); runs and samples stay.

        A start marker is left (see :func:`mark_start`) so `db check` knows which samples the
        set's entries must be a replay of. Refused while a live run learns into the set."""
        with self._write() as s:
            set_id = lock_set(s, name)
            if set_id is None:
                set_id = profile_set_id(s, name)  # raises, naming the sets there are
            refuse_while_learnt(s, name, self.stale_after_s, "reset")
            snaps = select(ProfileSnapshot.id).where(ProfileSnapshot.set_id == set_id)
            s.execute(delete(SnapshotEntry).where(SnapshotEntry.snapshot_id.in_(snaps)))
            s.execute(delete(ProfileSnapshot).where(ProfileSnapshot.set_id == set_id))
            s.execute(delete(Profile).where(Profile.set_id == set_id))
            s.execute(update(ProfileSet).where(ProfileSet.id == set_id).values(updated_at=utc_now()))
            mark_start(s, set_id, "(reset)", [])

    def replace_profiles(self, name: str, profiles: ProfileTable, provenance: Provenance | None = None) -> None:
        """Make the set's entries exactly ``profiles`` (creating the set if needed): import.
        Refused while a live run learns into the set."""
        rows = profile_table_rows(profiles)
        with self._write() as s:
            lock_set(s, name)
            refuse_while_learnt(s, name, self.stale_after_s, "import into")
            set_id = ensure_set_with(s, name, Provenance(), learning=False)
            # An import is what its file says it is: its provenance replaces the set's.
            p = provenance or Provenance()
            s.execute(update(ProfileSet).where(ProfileSet.id == set_id).values(
                layout_json=p.layout_json(), knowledge_digest=p.knowledge, alpha=p.alpha))
            replace_entries(s, set_id, rows)
            mark_start(s, set_id, "(import)", rows)

    def snapshot_profiles(
        self, name: str, label: str, run_id: int | None, trials_done: int, profiles: ProfileTable
    ) -> int:
        """Keep a copy of the set as it stands after ``trials_done`` trials; returns its id."""
        rows = profile_table_rows(profiles)
        with self._write() as s:
            snap = ProfileSnapshot(
                set_id=profile_set_id(s, name),
                run_id=run_id,
                label=label,
                trials_done=trials_done,
                created_at=utc_now(),
            )
            s.add(snap)
            s.flush()
            if rows:
                s.execute(insert(table_of(SnapshotEntry)), [{"snapshot_id": snap.id, **r} for r in rows])
            return snap.id

    def load_snapshots(self, name: str) -> list[tuple[str, int, ProfileTable]]:
        """(label, trials_done, profiles) of every snapshot of the set, in the order taken."""
        with self._read() as s:
            set_id = profile_set_id(s, name)
            snaps = list(
                s.execute(
                    select(ProfileSnapshot.id, ProfileSnapshot.label, ProfileSnapshot.trials_done)
                    .where(ProfileSnapshot.set_id == set_id, ProfileSnapshot.trials_done >= 0)  # no markers
                    .order_by(ProfileSnapshot.id)
                )
            )
            tables: dict[int, dict[tuple[int, str, float], ProcessProfile]] = {sid: {} for sid, _, _ in snaps}
            rows = s.execute(
                select(
                    SnapshotEntry.snapshot_id,
                    SnapshotEntry.problem_class,
                    SnapshotEntry.process,
                    SnapshotEntry.budget_ms,
                    SnapshotEntry.q,
                    SnapshotEntry.count,
                ).where(SnapshotEntry.snapshot_id.in_([sid for sid, _, _ in snaps]))
            )
            for sid, c, d, t, q, n in rows:
                tables[sid][(c, d, t)] = ProcessProfile(q, n)
            return [(label, done, ProfileTable(tables[sid])) for sid, label, done in snaps]

    # ----------------------------------------------------------------- knowledge

    def save_knowledge(self, knowledge: Knowledge) -> str:
        """Store a knowledge base once (by the sha256 of its JSON); returns that digest."""
        text = knowledge.to_json()
        digest = knowledge.digest()
        exists = select(KnowledgeRow.id).where(KnowledgeRow.digest == digest)
        with self._write() as s:
            if s.scalar(exists) is None:
                row = KnowledgeRow(seed=fit_int64(knowledge.seed, "knowledge seed"), digest=digest, json=text,
                                   created_at=utc_now())
                try:
                    # A savepoint: where writers are not serialised (PostgreSQL), another process
                    # may store the same knowledge between the check and the insert; its row is
                    # this one (content-addressed), so the refused insert is simply dropped.
                    with s.begin_nested():
                        s.add(row)
                        s.flush()
                except sa_exc.IntegrityError:
                    if s.scalar(exists) is None:
                        raise
        return digest

    def load_knowledge(self, seed: int, *, digest: str | None = None) -> Knowledge | None:
        """The most recently stored knowledge of that seed (or the one with that digest), if any.

        Knowledge also depends on the world and process settings; a caller that may have changed
        them should keep and pass the digest.
        """
        q = (
            select(KnowledgeRow.json)
            .where(KnowledgeRow.seed == seed)
            .order_by(KnowledgeRow.id.desc())
            .limit(1)
        )
        if digest is not None:
            q = q.where(KnowledgeRow.digest == digest)
        with self._read() as s:
            text = s.scalar(q)
        if text is None:
            return None
        try:
            return Knowledge.from_json(text)
        except ValueError as exc:
            raise StoreError(f"stored knowledge of seed {seed} is unreadable ({exc})") from None

