"""``delibctl db merge``: copy the studies of another store into this one, in one transaction.

The source is opened read-only by :func:`delibctl.store.mergesource.open_source` (a SQLite
file through ``mode=ro``: never created, never written, not even switched to WAL). Its studies, with their runs, trials, samples, the profile
sets they refer to (entries, snapshots, start markers) and the knowledge their batches name,
are read, digested, planned (:mod:`delibctl.store.mergeplan`: copy, skip or refuse) and written
into the target in one write transaction: a failure anywhere leaves the target as it was.

Row ids differ between stores, and two of delibctl's invariants depend on them: a profile set's
entries are the replay of its learners' samples in ``Sample.id`` order, and a start marker holds
the highest sample id stored when the set started afresh (``trials_done = -1 - w``,
rows.mark_start). So samples are inserted in the source's id order (and their new ids checked
to ascend), and every marker's watermark is translated to the new ids: the last copied sample at
or below the source's watermark, or, when none is, the target's highest sample id before the
merge (every sample the set's learners have is copied, and all of them come after it).

Content equality (what makes a second merge add nothing) is judged on results, as
:mod:`delibctl.store.fingerprint` does: names, configs, seeds, statuses and values, without row
ids, timestamps, wall-clock compute times or package versions.
"""

from __future__ import annotations

import bisect
import hashlib
from collections.abc import Collection, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, Protocol

from sqlalchemy import Table, func, insert, select, update
from sqlalchemy.orm import Session

from delibctl.store.errors import StoreError
from delibctl.store.learners import live_learner, lock_set
from delibctl.store.mergeplan import MergeRefused, Rename, SetFacts, StudyFacts, TargetFacts, plan_merge
from delibctl.store.models import (
    KnowledgeRow,
    Profile,
    ProfileSet,
    ProfileSnapshot,
    Run,
    Sample,
    SnapshotEntry,
    Study,
    Trial,
    table_of,
)
from delibctl.store.records import MergeReport
from delibctl.store.reuse import materialised_rows
from delibctl.store.rows import stale_cutoff

# The columns that make a row's content (what the digests cover): no ids, timestamps, wall
# times or package versions, as in fingerprint.RESULT_QUERIES.
_RUN_CONTENT = ("kind", "selector", "process", "profile_set", "learn", "config_json", "seed", "run_index",
                "trials_planned", "status")
_TRIAL_CONTENT = ("trial_index", "seed", "outcome", "duration_s", "steps", "extra_steps", "modelled_ms", "cycles",
                  "touched", "goal_bound", "reachable")
_SAMPLE_CONTENT = ("cycle", "problem_class", "process", "budget_ms", "error", "reward", "modelled_ms", "exploration",
                   "acted", "propensity")
_ENTRY = ("problem_class", "process", "budget_ms", "q", "count")


# --------------------------------------------------------------------------- reading rows


@dataclass
class Content:
    """Rows of some studies and the profile sets they use, each list in id order."""

    studies: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    samples: list[dict[str, Any]]
    sets: list[dict[str, Any]]
    profiles: list[dict[str, Any]]
    snapshots: list[dict[str, Any]]
    entries: list[dict[str, Any]]


def _rows(s: Session, query: Any) -> list[dict[str, Any]]:
    return [dict(r) for r in s.execute(query).mappings()]


def _set_names(studies: Sequence[dict[str, Any]], runs: Sequence[dict[str, Any]]) -> set[str]:
    return {r["profile_set"] for r in runs if r["profile_set"] is not None} | _config_strings(studies, "profile_set")


def _config_strings(studies: Sequence[dict[str, Any]], key: str) -> set[str]:
    """The string values of ``key`` in the studies' configs (a config that is not a JSON object,
    or a value that is not a string, names nothing)."""
    import json

    values = set()
    for st in studies:
        try:
            value = json.loads(st["config_json"]).get(key)
        except (ValueError, AttributeError):
            continue
        if isinstance(value, str):
            values.add(value)
    return values


def read_content(s: Session, studies: Collection[str] | None) -> Content:
    """Every study (``studies`` None) or those named, with what they refer to."""
    st_t, run_t, tr_t, sa_t = table_of(Study), table_of(Run), table_of(Trial), table_of(Sample)
    q_st = select(st_t).order_by(st_t.c.id)
    if studies is not None:
        q_st = q_st.where(st_t.c.name.in_(list(studies)))
    study_rows = _rows(s, q_st)
    chosen = select(st_t.c.id).where(st_t.c.name.in_([r["name"] for r in study_rows])) if studies is not None else None

    def of_studies(q: Any) -> Any:
        q = q.where(run_t.c.study_id.is_not(None))
        return q.where(run_t.c.study_id.in_(chosen)) if chosen is not None else q

    runs = _rows(s, of_studies(select(run_t)).order_by(run_t.c.id))
    trials = _rows(s, of_studies(select(tr_t).join(run_t, run_t.c.id == tr_t.c.run_id)).order_by(tr_t.c.id))
    samples = _rows(s, of_studies(select(sa_t).join(tr_t, tr_t.c.id == sa_t.c.trial_id)
                                  .join(run_t, run_t.c.id == tr_t.c.run_id)).order_by(sa_t.c.id))
    materialised_rows(s, runs, trials, samples)  # a run reading another's trials merges as copies of them
    names = sorted(_set_names(study_rows, runs))
    ps_t, snap_t = table_of(ProfileSet), table_of(ProfileSnapshot)
    sets = _rows(s, select(ps_t).where(ps_t.c.name.in_(names)).order_by(ps_t.c.id))
    set_ids = [r["id"] for r in sets]
    pr_t = table_of(Profile)
    profiles = _rows(s, select(pr_t).where(pr_t.c.set_id.in_(set_ids)).order_by(pr_t.c.id))
    snapshots = _rows(s, select(snap_t).where(snap_t.c.set_id.in_(set_ids)).order_by(snap_t.c.id))
    en_t = table_of(SnapshotEntry)
    entries = _rows(s, select(en_t).join(snap_t, snap_t.c.id == en_t.c.snapshot_id)
                    .where(snap_t.c.set_id.in_(set_ids)).order_by(en_t.c.snapshot_id))
    return Content(study_rows, runs, trials, samples, sets, profiles, snapshots, entries)


# --------------------------------------------------------------------------- digests


def _normalise_runs(runs: list[dict[str, Any]], s: Session, stale_after_s: float, side: str) -> None:
    """A 'running' run of a store nobody writes any more is interrupted (as `runs list` would
    mark it); one still heard from is refused: its store is being written."""
    running = [r for r in runs if r["status"] == "running"]
    if not running:
        return
    cutoff = stale_cutoff(stale_after_s)
    for r in running:
        heard = r["heartbeat_at"] or r["updated_at"]
        if heard >= cutoff:
            if side == "source":
                raise MergeRefused(
                    f"cannot merge: run {r['name']!r} in the source is still running (a live process is writing "
                    "the source); merge once it has finished"
                )
            continue  # a live run of the target stays as it is (and so differs from a copy)
        r["status"] = "interrupted"


class _Digest:
    def __init__(self) -> None:
        self._h = hashlib.sha256()

    def add(self, *values: Any) -> None:
        self._h.update(repr(values).encode())

    def hex(self) -> str:
        return self._h.hexdigest()


def study_digests(c: Content, rename: Rename) -> dict[int, str]:
    """Study id -> digest of its content as it would be stored under ``rename``."""
    samples_of: dict[int, list[dict[str, Any]]] = {}
    for x in c.samples:
        samples_of.setdefault(x["trial_id"], []).append(x)
    trials_of: dict[int, list[dict[str, Any]]] = {}
    for t in c.trials:
        trials_of.setdefault(t["run_id"], []).append(t)
    runs_of: dict[int, list[dict[str, Any]]] = {}
    for r in c.runs:
        runs_of.setdefault(r["study_id"], []).append(r)
    out = {}
    for st in c.studies:
        d = _Digest()
        d.add(rename.study_config(st["name"], st["config_json"]), st["seed"], st["status"])
        for r in sorted(runs_of.get(st["id"], []), key=lambda r: r["name"]):
            content = dict(r, profile_set=rename.optional(r["profile_set"]),
                           config_json=rename.run_config(r["name"], r["config_json"]))
            d.add(rename.name(r["name"]), *(content[k] for k in _RUN_CONTENT))
            for t in sorted(trials_of.get(r["id"], []), key=lambda t: t["trial_index"]):
                d.add(*(t[k] for k in _TRIAL_CONTENT))
                for x in samples_of.get(t["id"], []):  # in id order: the order learnt
                    d.add(*(x[k] for k in _SAMPLE_CONTENT))
        out[st["id"]] = d.hex()
    return out


def set_digests(c: Content, rename: Rename) -> dict[int, str]:
    """Profile set id -> digest of its provenance, entries and snapshots (markers by label and
    entries only: their watermark is a row id, which differs from store to store)."""
    entries_of: dict[int, list[tuple[Any, ...]]] = {}
    for e in c.entries:
        entries_of.setdefault(e["snapshot_id"], []).append(tuple(e[k] for k in _ENTRY))
    out = {}
    for ps in c.sets:
        d = _Digest()
        d.add(ps["alpha"], ps["layout_json"], ps["knowledge_digest"])  # the provenance is part of the set
        for p in sorted(tuple(p[k] for k in _ENTRY) for p in c.profiles if p["set_id"] == ps["id"]):
            d.add(*p)
        for snap in (x for x in c.snapshots if x["set_id"] == ps["id"]):
            done = snap["trials_done"]
            d.add(rename.label(snap["label"], done), done if done >= 0 else "start", *sorted(entries_of.get(snap["id"], [])))
        out[ps["id"]] = d.hex()
    return out


def _facts(c: Content, rename: Rename) -> tuple[list[StudyFacts], list[SetFacts]]:
    digests = study_digests(c, rename)
    runs_of: dict[int, list[dict[str, Any]]] = {}
    for r in c.runs:
        runs_of.setdefault(r["study_id"], []).append(r)
    studies = []
    for st in c.studies:
        runs = runs_of.get(st["id"], [])
        learns = {r["profile_set"] for r in runs if r["learn"] and r["profile_set"] is not None}
        reads = _set_names([st], runs) - learns
        studies.append(StudyFacts(
            rename.name(st["name"]), digests[st["id"]], tuple(rename.name(r["name"]) for r in runs),
            tuple(sorted(rename.name(n) for n in reads)), tuple(sorted(rename.name(n) for n in learns)),
        ))
    set_dig = set_digests(c, rename)
    sets = [SetFacts(rename.name(ps["name"]), set_dig[ps["id"]]) for ps in c.sets]
    return studies, sets


# --------------------------------------------------------------------------- the merge


class SqlSide(Protocol):
    """What a merge needs of either store: sessions on its database, and how to name it.

    :class:`delibctl.store.sqlstore.Store` is one; it is not imported here, because it
    imports this module to merge (a cycle otherwise), and it checks that both sides are SQL
    stores before calling :func:`merge_into`."""

    _where: str
    stale_after_s: float

    def _read(self) -> AbstractContextManager[Session]: ...

    def _write(self) -> AbstractContextManager[Session]: ...


def merge_into(target: SqlSide, source: SqlSide, prefix: str = "") -> MergeReport:
    """Copy ``source``'s studies into ``target``, all in one transaction."""
    rename = Rename(prefix)
    report = MergeReport(source._where, target._where, prefix)
    with source._read() as s:
        src = read_content(s, None)
        _normalise_runs(src.runs, s, target.stale_after_s, "source")
        report.left_out = _left_out(s, src)
        knowledge = _knowledge(s, src)
    studies, sets = _facts(src, rename)
    with target._write() as t:
        facts = _target_facts(t, studies, sets, target.stale_after_s)
        plan = plan_merge(studies, sets, facts, prefix)
        report.skipped = list(plan.skip)
        report.copied = list(plan.copy)
        if plan.copy:
            report.counts = _copy(t, src, knowledge, plan.copy, plan.sets, rename)
    return report


def _left_out(s: Session, c: Content) -> list[str]:
    """What the merge does not copy because no study refers to it (said, never silent)."""
    out = []
    run_t = table_of(Run)
    loose = s.scalar(select(func.count()).select_from(run_t).where(run_t.c.study_id.is_(None))) or 0
    if loose:
        out.append(f"{loose} run(s) of no study")
    used = {r["name"] for r in c.sets}
    others = [n for n in s.scalars(select(ProfileSet.name).order_by(ProfileSet.name)) if n not in used]
    if others:
        out.append(f"{len(others)} profile set(s) no study uses ({', '.join(map(repr, others[:3]))}"
                   f"{', ...' if len(others) > 3 else ''})")
    # A set learnt into by a run of no study could not be replayed from the copied samples.
    learnt = s.execute(select(Run.name, Run.profile_set).where(Run.study_id.is_(None), Run.learn.is_(True),
                                                              Run.profile_set.in_(sorted(used))).limit(1)).first()
    if learnt is not None:
        raise MergeRefused(
            f"cannot merge: profile set {learnt[1]!r} is learnt into by run {learnt[0]!r}, which belongs to no "
            "study and so would not be copied (the copied set would not be a replay of its samples)"
        )
    return out


def _knowledge(s: Session, c: Content) -> list[dict[str, Any]]:
    """The knowledge rows the source's batches name (``knowledge_digest``)."""
    digests = _config_strings(c.studies, "knowledge_digest")
    k = table_of(KnowledgeRow)
    return _rows(s, select(k).where(k.c.digest.in_(sorted(digests))).order_by(k.c.id))


def _target_facts(t: Session, studies: Sequence[StudyFacts], sets: Sequence[SetFacts], stale_after_s: float) -> TargetFacts:
    have = read_content(t, [st.name for st in studies])
    _normalise_runs(have.runs, t, stale_after_s, "target")
    same = Rename("")
    by_id = study_digests(have, same)
    study_digest = {st["name"]: by_id[st["id"]] for st in have.studies}
    run_names = [r for st in studies for r in st.runs]
    owners: dict[str, str | None] = {}
    for chunk in range(0, len(run_names), 500):  # IN lists of bounded length
        rows = t.execute(select(Run.name, Study.name).outerjoin(Study, Study.id == Run.study_id)
                         .where(Run.name.in_(run_names[chunk:chunk + 500]))).all()
        owners.update({r: o for r, o in rows})
    names = [ps.name for ps in sets]
    ps_t = table_of(ProfileSet)
    target_sets = Content([], [], [], [], _rows(t, select(ps_t).where(ps_t.c.name.in_(names))), [], [], [])
    ids = [r["id"] for r in target_sets.sets]
    pr_t = table_of(Profile)
    target_sets.profiles = _rows(t, select(pr_t).where(pr_t.c.set_id.in_(ids)))
    snap_t, en_t = table_of(ProfileSnapshot), table_of(SnapshotEntry)
    target_sets.snapshots = _rows(t, select(snap_t).where(snap_t.c.set_id.in_(ids)).order_by(snap_t.c.id))
    target_sets.entries = _rows(t, select(en_t).join(snap_t, snap_t.c.id == en_t.c.snapshot_id)
                                .where(snap_t.c.set_id.in_(ids)))
    set_by_id = set_digests(target_sets, same)
    set_digest = {r["name"]: set_by_id[r["id"]] for r in target_sets.sets}
    live = {}
    for name in names:
        lock_set(t, name)  # the one-learner rule's lock (learners.py), then the check
        found = live_learner(t, name, stale_after_s)
        if found is not None:
            live[name] = found[0]
    return TargetFacts(study_digest, owners, set_digest, live)


def _insert(t: Session, table: Table, rows: list[dict[str, Any]]) -> list[int]:
    """Insert ``rows`` in order; their new ids, in the same order."""
    if not rows:
        return []
    stmt = insert(table).returning(table.c.id, sort_by_parameter_order=True)
    return list(t.execute(stmt, rows).scalars())


def _ascending(ids: list[int], floor: int, what: str) -> None:
    """Refuse (rolling back) ids that do not follow the source's order: `db check` replays
    samples, and finds a set's last start marker, by id."""
    if any(b <= a for a, b in zip([floor, *ids], ids)):
        raise StoreError(f"cannot merge: the target gave the copied {what} ids out of order; nothing was merged")


def _copy(t: Session, c: Content, knowledge: list[dict[str, Any]], studies: Sequence[str], sets: Sequence[str],
          rename: Rename) -> dict[str, int]:
    """Write the planned rows into the target session; counts by table."""
    wanted = set(studies)
    chosen = [st for st in c.studies if rename.name(st["name"]) in wanted]
    counts: dict[str, int] = {}
    counts["knowledge"] = _copy_knowledge(t, knowledge)
    set_ids, copied_sets = _copy_sets(t, c, sets, rename)
    counts["profile_sets"] = len(set_ids)
    counts["profiles"] = sum(1 for p in c.profiles if p["set_id"] in set_ids)
    study_ids = dict(zip((st["id"] for st in chosen), _copy_studies(t, chosen, c.studies, rename)))
    counts["studies"] = len(study_ids)
    runs = [r for r in c.runs if r["study_id"] in study_ids]
    run_ids = dict(zip((r["id"] for r in runs), _copy_runs(t, runs, study_ids, rename)))
    counts["runs"] = len(run_ids)
    trials = [x for x in c.trials if x["run_id"] in run_ids]
    trial_ids = dict(zip((x["id"] for x in trials), _insert(t, table_of(Trial), [
        {**{k: v for k, v in x.items() if k != "id"}, "run_id": run_ids[x["run_id"]]} for x in trials])))
    counts["trials"] = len(trial_ids)
    base = t.scalar(select(func.max(Sample.id))) or 0
    samples = [x for x in c.samples if x["trial_id"] in trial_ids]
    new_ids = _copy_samples(t, samples, trial_ids)
    _ascending(new_ids, base, "sample")
    counts["samples"] = len(new_ids)
    moved = ([x["id"] for x in samples], new_ids)
    counts["snapshots"] = _copy_snapshots(t, c, copied_sets, run_ids, moved, base, rename)
    return counts


def _copy_knowledge(t: Session, rows: list[dict[str, Any]]) -> int:
    k = table_of(KnowledgeRow)
    have = set(t.scalars(select(k.c.digest).where(k.c.digest.in_([r["digest"] for r in rows]))))
    new = [{key: v for key, v in r.items() if key != "id"} for r in rows if r["digest"] not in have]
    return len(_insert(t, k, new))  # content-addressed: a digest already here is the same knowledge


def _copy_sets(t: Session, c: Content, names: Sequence[str], rename: Rename) -> tuple[dict[int, int], list[dict[str, Any]]]:
    wanted = set(names)
    rows = [ps for ps in c.sets if rename.name(ps["name"]) in wanted]
    new = _insert(t, table_of(ProfileSet), [
        {**{k: v for k, v in ps.items() if k != "id"}, "name": rename.name(ps["name"])} for ps in rows])
    ids = dict(zip((ps["id"] for ps in rows), new))
    profiles = [{**{k: v for k, v in p.items() if k != "id"}, "set_id": ids[p["set_id"]]}
                for p in c.profiles if p["set_id"] in ids]
    if profiles:
        t.execute(insert(table_of(Profile)), profiles)
    return ids, rows


def _copy_studies(t: Session, studies: list[dict[str, Any]], every: list[dict[str, Any]], rename: Rename) -> list[int]:
    """The rows, then their parents by name: a parent is copied beside its parts or is in the
    target already (a study migrated to revision 0008 has its row after its batches' rows)."""
    ids = _insert(t, table_of(Study), [
        {**{k: v for k, v in st.items() if k != "id"}, "name": rename.name(st["name"]), "parent_id": None,
         "config_json": rename.study_config(st["name"], st["config_json"])} for st in studies])
    name_of = {st["id"]: st["name"] for st in every}
    for st, new in zip(studies, ids, strict=True):
        if st.get("parent_id") in name_of:
            parent = t.scalar(select(Study.id).where(Study.name == rename.name(name_of[st["parent_id"]])))
            t.execute(update(Study).where(Study.id == new).values(parent_id=parent))
    return ids


def _copy_runs(t: Session, runs: list[dict[str, Any]], study_ids: dict[int, int], rename: Rename) -> list[int]:
    return _insert(t, table_of(Run), [
        {**{k: v for k, v in r.items() if k != "id"}, "name": rename.name(r["name"]),
         "study_id": study_ids[r["study_id"]], "profile_set": rename.optional(r["profile_set"]),
         "config_json": rename.run_config(r["name"], r["config_json"])} for r in runs])


def _copy_samples(t: Session, samples: list[dict[str, Any]], trial_ids: dict[int, int]) -> list[int]:
    return _insert(t, table_of(Sample), [
        {**{k: v for k, v in x.items() if k != "id"}, "trial_id": trial_ids[x["trial_id"]]} for x in samples])


def _copy_snapshots(t: Session, c: Content, sets: list[dict[str, Any]], run_ids: dict[int, int],
                    moved: tuple[list[int], list[int]], base: int, rename: Rename) -> int:
    """The copied sets' snapshots in the source's order, start markers' watermarks translated."""
    old, new = moved
    set_ids = {ps["id"]: t.scalar(select(ProfileSet.id).where(ProfileSet.name == rename.name(ps["name"])))
               for ps in sets}

    def watermark(w: int) -> int:
        k = bisect.bisect_right(old, w)  # old: ascending (read in id order)
        return new[k - 1] if k else base

    snaps = [x for x in c.snapshots if x["set_id"] in set_ids]
    rows = []
    for x in snaps:
        done = x["trials_done"]
        rows.append({
            "set_id": set_ids[x["set_id"]], "run_id": run_ids.get(x["run_id"]) if x["run_id"] is not None else None,
            "label": rename.label(x["label"], done),
            "trials_done": done if done >= 0 else -1 - watermark(-1 - done),
            "created_at": x["created_at"],
        })
    floor = t.scalar(select(func.max(ProfileSnapshot.id))) or 0
    ids = _insert(t, table_of(ProfileSnapshot), rows)
    _ascending(ids, floor, "snapshot")
    snap_ids = dict(zip((x["id"] for x in snaps), ids))
    entries = [{**e, "snapshot_id": snap_ids[e["snapshot_id"]]} for e in c.entries if e["snapshot_id"] in snap_ids]
    if entries:
        t.execute(insert(table_of(SnapshotEntry)), entries)
    return len(ids)


__all__ = ["MergeRefused", "MergeReport", "SqlSide", "merge_into", "read_content", "set_digests", "study_digests"]
