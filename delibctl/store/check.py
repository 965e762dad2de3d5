"""``delibctl db check``: SQLite's own integrity check, then delibctl's invariants.

What is checked, in order (a failing step stops the ones that need it):

1. **The file.** It is an SQLite file of whole pages (:func:`engine.check_sqlite_file`),
   ``PRAGMA integrity_check`` says ``ok`` and ``PRAGMA foreign_key_check`` finds no orphan row.
2. **The schema** is this delibctl's head revision (an older one needs ``db upgrade`` first).
3. **Numbers.** No NaN (stored as NULL) or infinity in any float column of trials, samples,
   profiles, snapshot entries or profile sets; every sample's reward is minus its error and its
   error is not negative.
4. **Whole trials.** Each trial's samples cover its cycles ``0 .. cycles-1``, exactly one of
   them acted in each cycle, and there are ``cycles x scored arms`` of them, as the run's batch
   recorded when it was created (its plan's :class:`~delibctl.store.records.ScoredArms`,
   from the processes the run built, a plugin's included); where the record names the arms,
   each of them has ``cycles`` samples and no other arm has any. A training or validation run
   scores every budget of its process each cycle (every arm of every process with
   ``learning.from_all_arms``), a run with ``score_all_arms`` every arm, any other run the one
   arm that acts. A run stored before the record existed is counted from its stored config as
   delibctl then did (the paper's processes only; a plugin's is only checked for whole
   cycles). An acting sample's propensity (revision 0006; NULL: not recorded) is in (0, 1];
   a sample that did not act has none.
5. **Outcome facts** (revision 0004; a NULL is "not recorded" and satisfies everything): an
   ``intercepted`` trial touched the goalie, and a trial that touched it is not out of reach (the
   reachability ceiling proves out of reach only what no goalie could touch). The first is
   checked on trials that record a scene fact (goal-bound or reachable): ``touched`` is a plain
   flag whose default is False, so on a trial stored by a trial loop that computed none of these
   facts it says nothing.
6. **Runs.** Trial indices lie in ``0 .. trials_planned-1``; a completed run has all its trials;
   a run marked running, and a batch or study marked running with no running run in it
   (:func:`~delibctl.store.statuses.orphaned_running`), are noted (a live process, or one that died).
7. **Profiles = replay of samples.** A profile set's entries are exactly (keys, Q bit for bit,
   counts) what the paper's rule gives when the samples of the runs that learn into it
   (``learn`` true, ``profile_set`` its name) are replayed in insertion order (``Sample.id``),
   each with its run's alpha (from the run's config, the config default where it has none), starting from
   the set's last *start marker*: ``profiles reset`` and ``profiles import`` leave one (with the
   imported entries and the highest sample id then stored), so only later samples count; a set
   never reset or imported starts empty. Two runs learning into one set at the same time lose
   each other's updates, and that shows here as a violation. A set reset or imported while a
   run was learning into it (that run has samples on both sides of the marker) is reported as
   *not checked* instead. Sets reset or imported by a delibctl older than this check have no
   marker and are replayed from empty.

On PostgreSQL step 1 is the server's (it has no file to check and always enforces foreign
keys); steps 2-7 are the same SQL on either database.

Snapshots are only checked for numbers (3). Reads only: nothing is written, except what
SQLite itself does when opening a database (rolling back a crashed writer's journal).
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import case, func, select

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.store.models import Profile, ProfileSet, ProfileSnapshot, Run, Sample, SnapshotEntry, Trial
from delibctl.store.records import PLAN_INDEX, ScoredArms
from delibctl.store.reuse import ROWS_OF, reading, reference_problems
from delibctl.store.statuses import orphaned_running

_MAX_DOUBLE = "1.7976931348623157e308"
_FLOAT_COLUMNS = {
    "trials": ("duration_s", "modelled_ms"),
    "samples": ("budget_ms", "error", "reward", "modelled_ms", "wall_ms"),
    "profiles": ("budget_ms", "q"),
    "snapshot_entries": ("budget_ms", "q"),
}
_EXAMPLES = 3  # ids named per violation


@dataclass
class CheckReport:
    where: str
    violations: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    checked_sets: list[str] = field(default_factory=list)
    skipped_sets: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    file_checked: bool = False  # SQLite's integrity_check ran (and passed): not on a server database

    @property
    def ok(self) -> bool:
        return not self.violations

    def as_dict(self) -> dict[str, Any]:
        return {
            "database": self.where, "ok": self.ok, "violations": self.violations, "notes": self.notes,
            "checked_sets": self.checked_sets, "skipped_sets": self.skipped_sets, "counts": self.counts,
        }


def check_database(url: str) -> CheckReport:
    """Check the database at ``url``; a missing file or a directory is a StoreError (nothing to check)."""
    from delibctl.store.engine import check_sqlite_file, refuse_no_file, sqlite_path, where_of
    from delibctl.store.errors import StoreError
    from delibctl.store.sqlstore import Store

    path = sqlite_path(url)
    report = CheckReport(where_of(url, path))
    if path is not None:
        refuse_no_file(path, "nothing to check")
        try:
            check_sqlite_file(path)
        except StoreError as exc:
            report.violations.append(str(exc))
            return report
        if not _sqlite_checks(path, report):
            return report
        report.file_checked = True
    else:
        # A server database has no file to check; its foreign keys are always enforced.
        report.notes.append("not an SQLite file: integrity_check skipped (the server keeps its own pages)")
    try:
        store = Store.open(url, create=False)
    except StoreError as exc:
        report.violations.append(str(exc))
        return report
    try:
        with store._read() as s:
            _numbers(s, report)
            _trials(s, report)
            _outcomes(s, report)
            _runs(s, report)
            _profiles(s, report)
    except StoreError as exc:
        report.violations.append(str(exc))
    finally:
        store.close()
    return report


def _sqlite_checks(path: Any, report: CheckReport) -> bool:
    try:
        con = sqlite3.connect(str(path), timeout=10)
    except sqlite3.Error as exc:
        report.violations.append(f"cannot open {path} ({exc})")
        return False
    try:
        rows = [r[0] for r in con.execute("PRAGMA integrity_check(20)")]
        if rows != ["ok"]:
            # A row may hold several problems, one a line ("*** in database main ***" then the
            # pages): each is a violation of its own, so every printed line says "error:".
            report.violations.extend(f"integrity_check: {line}" for r in rows for line in str(r).splitlines()
                                     if line.strip())
            return False
        orphans = Counter((t, parent) for t, _rowid, parent, _fk in con.execute("PRAGMA foreign_key_check"))
        for (table, parent), n in sorted(orphans.items()):
            report.violations.append(f"{table}: {n} row(s) refer to a missing {parent} row")
        return True
    except sqlite3.DatabaseError as exc:
        report.violations.append(f"{path} is not a delibctl database ({exc})")
        return False
    finally:
        con.close()


def _ids(rows: Iterable[Any]) -> str:
    ids = [str(r[0]) for r in rows]
    more = "" if len(ids) <= _EXAMPLES else ", ..."
    return ", ".join(ids[:_EXAMPLES]) + more


def _numbers(s: Any, report: CheckReport) -> None:
    conn = s.connection()
    for table, columns in _FLOAT_COLUMNS.items():
        key = "snapshot_id" if table == "snapshot_entries" else "id"
        for col in columns:
            rows = conn.exec_driver_sql(
                f"SELECT {key} FROM {table} WHERE {col} IS NULL OR abs({col}) > {_MAX_DOUBLE} ORDER BY {key}"
            ).fetchall()
            if rows:
                report.violations.append(
                    f"{table}.{col}: {len(rows)} NaN or infinite value(s) ({key} {_ids(rows)})"
                )
    rows = conn.exec_driver_sql(
        f"SELECT id FROM profile_sets WHERE alpha IS NOT NULL AND abs(alpha) > {_MAX_DOUBLE}"
    ).fetchall()
    if rows:
        report.violations.append(f"profile_sets.alpha: {len(rows)} infinite value(s) (id {_ids(rows)})")
    rows = conn.exec_driver_sql("SELECT id FROM samples WHERE error < 0 ORDER BY id").fetchall()
    if rows:
        report.violations.append(f"samples.error: {len(rows)} negative prediction error(s) (id {_ids(rows)})")
    rows = conn.exec_driver_sql("SELECT id FROM samples WHERE reward != -error ORDER BY id").fetchall()
    if rows:
        report.violations.append(f"samples.reward: {len(rows)} reward(s) that are not minus the error (id {_ids(rows)})")
    rows = conn.exec_driver_sql(
        "SELECT id FROM samples WHERE propensity IS NOT NULL AND (NOT acted OR NOT (propensity > 0 AND propensity <= 1)) "
        "ORDER BY id").fetchall()
    if rows:
        report.violations.append(f"samples.propensity: {len(rows)} outside (0, 1] or on a sample that did not act "
                                 f"(id {_ids(rows)})")


def _recorded_arms(config_json: str) -> ScoredArms | None:
    """What the run's batch recorded its trials score per cycle (its plan's ScoredArms); None
    for a run stored before the record existed. ValueError: a record there but unreadable."""
    try:
        data = json.loads(config_json)
    except ValueError:
        return None
    if not isinstance(data, dict) or PLAN_INDEX not in data:
        return None
    index, plans = data[PLAN_INDEX], data.get("plans")
    if (not isinstance(index, int) or not isinstance(plans, list) or not 0 <= index < len(plans)
            or not isinstance(plans[index], dict)):
        raise ValueError(f"{PLAN_INDEX} {index!r} names no stored plan")
    return ScoredArms.from_dict(plans[index].get(ScoredArms.KEY))


def _scored_per_cycle(run_kind: str, process: str | None, config_json: str) -> int | None:
    """Samples per cycle a run's trials must have, worked out from the stored config as delibctl
    did before batches recorded it: only for runs stored before then (their plans carry no
    ScoredArms). None when the stored config cannot say (a plugin's process)."""
    try:
        data = json.loads(config_json)
    except ValueError:
        return None
    plans = data.get("plans") if isinstance(data, dict) else None
    all_arms = bool(plans and isinstance(plans[0], dict) and plans[0].get("score_all_arms"))
    if run_kind not in ("train", "validate") and not all_arms:
        return 1
    try:
        from delibctl.config import from_mapping
        from delibctl.deliberation import PROCESS_NAMES
        from delibctl.registry import PROCESSES

        cfg = from_mapping(data.get("config", data) if isinstance(data, dict) else {})
    except (ValueError, TypeError, AttributeError):
        return None
    # A training run may score every arm too (learning.from_all_arms).
    if all_arms or cfg.learning.from_all_arms:  # every arm of the paper's three processes, each cycle
        if process not in ("coordinated", "random", *PROCESS_NAMES):
            return None  # a plugin's selector may run a plugin's process too: not counted here
        return sum(len(PROCESSES.load(name).links_of(cfg.processes)) for name in PROCESS_NAMES)
    if process in PROCESS_NAMES:
        return len(PROCESSES.load(process).links_of(cfg.processes))
    return None


def _scored(s: Any, report: CheckReport) -> dict[int, ScoredArms | int | None]:
    """Per run: the recorded ScoredArms, else (a run stored before the record) the count worked
    out from its config, else None (then whole cycles are all that is checked)."""
    out: dict[int, ScoredArms | int | None] = {}
    for rid, kind, process, selector, config_json in s.execute(
        select(Run.id, Run.kind, Run.process, Run.selector, Run.config_json).order_by(Run.id)
    ):
        try:
            recorded = _recorded_arms(config_json)
        except ValueError as exc:
            report.violations.append(f"run {rid}: its record of the arms scored per cycle is unreadable ({exc})")
            out[rid] = None
            continue
        out[rid] = recorded if recorded is not None else _scored_per_cycle(kind, process or selector, config_json)
    return out


def _arm_counts(s: Any, trial_ids: set[int]) -> dict[int, Counter[tuple[str, float]]]:
    """Per trial of ``trial_ids``: how many samples each (process, budget) has."""
    out: dict[int, Counter[tuple[str, float]]] = {}
    if not trial_ids:
        return out
    q = (select(Sample.trial_id, Sample.process, Sample.budget_ms, func.count(Sample.id))
         .group_by(Sample.trial_id, Sample.process, Sample.budget_ms))
    for tid, process, budget, n in s.execute(q):
        if tid in trial_ids:  # filtered here: an IN list of every trial would outgrow SQL's limits
            out.setdefault(tid, Counter())[(process, budget)] = n
    return out


def _wrong_arm(arms: tuple[tuple[str, float], ...], counts: Counter[tuple[str, float]], cycles: int) -> str | None:
    """The first arm whose samples are not ``cycles`` (a recorded arm) or none (any other)."""
    want = dict.fromkeys(arms, cycles)
    for arm in sorted(set(want) | set(counts)):
        if counts.get(arm, 0) != want.get(arm, 0):
            return f"{arm[0]} {arm[1]:g} ms: {counts.get(arm, 0)} for {cycles} cycles"
    return None


def _trials(s: Any, report: CheckReport) -> None:
    scored = _scored(s, report)
    stats = (
        select(
            Sample.trial_id,
            func.count(Sample.id).label("n"),
            func.count(func.distinct(Sample.cycle)).label("distinct"),
            func.min(Sample.cycle).label("lo"),
            func.max(Sample.cycle).label("hi"),
            func.sum(case((Sample.acted.is_(True), 1), else_=0)).label("acted"),
        )
        .group_by(Sample.trial_id)
        .subquery()
    )
    rows = s.execute(
        select(Trial.id, Trial.run_id, Trial.trial_index, Trial.cycles,
               func.coalesce(stats.c.n, 0), func.coalesce(stats.c.distinct, 0),
               stats.c.lo, stats.c.hi, func.coalesce(stats.c.acted, 0))
        .outerjoin(stats, stats.c.trial_id == Trial.id)
        .order_by(Trial.id)
    ).all()
    report.counts["trials"] = len(rows)
    report.counts["samples"] = int(sum(r[4] for r in rows))
    named = {rid for rid, rec in scored.items() if isinstance(rec, ScoredArms) and rec.arms is not None}
    arm_counts = _arm_counts(s, {r[0] for r in rows if r[1] in named})
    bad: dict[str, list[str]] = {}
    for tid, rid, index, cycles, n, distinct, lo, hi, acted in rows:
        rec = scored.get(rid)
        k = rec.per_cycle if isinstance(rec, ScoredArms) else rec
        where = f"run {rid} trial {index}"
        if cycles < 0:
            bad.setdefault("a negative cycle count", []).append(where)
            continue
        if k is not None and n != cycles * k:
            bad.setdefault(f"samples != cycles x {k} scored arm(s)", []).append(f"{where} ({n} for {cycles} cycles)")
        elif k is None and cycles and n % cycles:
            bad.setdefault("samples not a whole number per cycle", []).append(f"{where} ({n} for {cycles} cycles)")
        if isinstance(rec, ScoredArms) and rec.arms is not None:
            wrong = _wrong_arm(rec.arms, arm_counts.get(tid, Counter()), cycles)
            if wrong is not None:
                bad.setdefault("samples are not cycles x each recorded arm", []).append(f"{where} ({wrong})")
        if distinct != cycles or (cycles and (lo != 0 or hi != cycles - 1)):
            bad.setdefault("samples do not cover cycles 0..cycles-1", []).append(where)
        if acted != cycles:
            bad.setdefault("not exactly one acting sample per cycle", []).append(f"{where} ({acted} for {cycles} cycles)")
    for reason, wheres in bad.items():
        more = "" if len(wheres) <= _EXAMPLES else f", ... ({len(wheres)} trials)"
        report.violations.append(f"trials: {reason}: {', '.join(wheres[:_EXAMPLES])}{more}")


# (what must hold, SQL selecting the trials where it does not); NULL compares as unknown, so
# a trial stored before revision 0004 never matches. The flags are tested as booleans, not
# compared with 0 or 1: PostgreSQL has no boolean = integer operator, SQLite reads either.
_OUTCOME_RULES = (
    ("intercepted but not touched",
     "outcome = 'intercepted' AND NOT touched AND (goal_bound IS NOT NULL OR reachable IS NOT NULL)"),
    ("touched but out of reach by the reachability ceiling", "touched AND NOT reachable"),
)


def _outcomes(s: Any, report: CheckReport) -> None:
    conn = s.connection()
    for what, where in _OUTCOME_RULES:
        rows = conn.exec_driver_sql(
            f"SELECT t.run_id, t.trial_index FROM trials t WHERE {where} ORDER BY t.id"
        ).fetchall()
        if rows:
            wheres = [f"run {rid} trial {index}" for rid, index in rows]
            more = "" if len(wheres) <= _EXAMPLES else f", ... ({len(wheres)} trials)"
            report.violations.append(f"trials: {what}: {', '.join(wheres[:_EXAMPLES])}{more}")


def _runs(s: Any, report: CheckReport) -> None:
    rows = s.execute(
        select(Run.id, Run.name, Run.status, Run.trials_planned,
               func.count(Trial.id), func.min(Trial.trial_index), func.max(Trial.trial_index))
        .outerjoin(Trial, Trial.run_id == ROWS_OF)  # a run reading another's has its trials
        .group_by(Run.id)
        .order_by(Run.id)
    ).all()
    report.counts["runs"] = len(rows)
    report.violations += reference_problems(s)
    for rid, name, status, planned, done, lo, hi in rows:
        if done and (lo < 0 or hi >= planned):
            report.violations.append(f"run {name!r}: trial index outside 0..{planned - 1} (have {lo}..{hi})")
        if status == "completed" and done != planned:
            report.violations.append(f"run {name!r}: completed with {done} of its {planned} trials")
        if status == "running":
            report.notes.append(f"run {name!r} is marked running (a live process, or one that died: see `runs list`)")
    for _, name, _ in orphaned_running(s):
        report.notes.append(f"{name!r} is marked running with no running run in it (a process stopped between two "
                            "runs, or a store from before revision 0009): `runs list` marks it interrupted once stale")


def _alpha_of(config_json: str) -> float:
    """The alpha a run learnt with, read from its config and nowhere else. The run's config (its
    batch's, copied into each run) is what the learner was handed (experiments.runs passes
    cfg.learning.alpha to every update), so it is the authority; the set's alpha is only a
    record of it, used to refuse learning under another alpha, and is unknown for a set
    imported without provenance. A config that does not say means the default, as a config
    missing a setting does everywhere."""
    try:
        data = json.loads(config_json)
        cfg = data.get("config", data)
        value = cfg["learning"]["alpha"]
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            return float(value)
    except (ValueError, TypeError, KeyError, AttributeError):
        pass
    from delibctl.config import LearningConfig

    return LearningConfig().alpha  # the one default


def _set_start(s: Any, set_id: int) -> tuple[ProfileTable, int, str]:
    """Where a set last started afresh: its latest reset or import marker, else empty. The
    entries it started from, the highest sample id stored then, and what the start was."""
    marker = s.execute(
        select(ProfileSnapshot.id, ProfileSnapshot.label, ProfileSnapshot.trials_done)
        .where(ProfileSnapshot.set_id == set_id, ProfileSnapshot.trials_done < 0)
        .order_by(ProfileSnapshot.id.desc()).limit(1)
    ).first()
    if marker is None:
        return ProfileTable(), 0, "it was created"
    base = ProfileTable({
        (c, d, t): ProcessProfile(q, n)
        for c, d, t, q, n in s.execute(
            select(SnapshotEntry.problem_class, SnapshotEntry.process, SnapshotEntry.budget_ms,
                   SnapshotEntry.q, SnapshotEntry.count).where(SnapshotEntry.snapshot_id == marker.id)
        )
    })
    return base, -1 - marker.trials_done, f"its last {marker.label.strip('()')}"


def _straddling_run(s: Any, runs: dict[int, str], watermark: int) -> int | None:
    """A learning run with samples on both sides of the watermark (the set started afresh while
    it learnt into it, so no replay can say what the set should hold), or None."""
    if not runs:
        return None
    straddling = s.scalars(
        select(Run.id).select_from(Trial).join(Sample, Sample.trial_id == Trial.id)
        .join(Run, reading(s, list(runs)))  # a run reading another's samples learnt them
        .group_by(Run.id)
        .having(func.min(Sample.id) <= watermark, func.max(Sample.id) > watermark)
    ).all()
    return straddling[0] if straddling else None


def _replayed(s: Any, base: ProfileTable, runs: dict[int, str], alphas: dict[int, float], watermark: int) -> ProfileTable:
    """``base`` with the learning runs' samples after the watermark learnt in id order, each at
    its run's alpha. ValueError: a sample that cannot be learnt."""
    replay = base.copy()
    if runs:
        q = (
            select(Run.id, Sample.problem_class, Sample.process, Sample.budget_ms, Sample.error)
            .select_from(Sample)
            .join(Trial, Trial.id == Sample.trial_id)
            .join(Run, reading(s, list(runs)))
            .where(Sample.id > watermark)
            .order_by(Sample.id)
        )
        for rid, c, d, t, e in s.execute(q):
            replay.learn(c, d, t, e, alphas[rid])
    return replay


def _profile_mismatch(name: str, stored: dict[Any, Any], want: dict[Any, Any], origin: str) -> str | None:
    """What differs between the stored entries and the replay's (the first of them), or None."""
    wrong = sorted(k for k in set(stored) | set(want) if stored.get(k) != want.get(k))
    if not wrong:
        return None
    c, d, t = wrong[0]
    got, exp = stored.get(wrong[0]), want.get(wrong[0])
    show = lambda v: "none" if v is None else f"Q {v[0]!r} after {v[1]} samples"
    return (f"profile set {name!r}: {len(wrong)} entr{'y differs' if len(wrong) == 1 else 'ies differ'} from a replay of "
            f"its runs' samples since {origin} (first: class {c} {d} {t:g} ms: stored {show(got)}, "
            f"replay {show(exp)})")


def _profiles(s: Any, report: CheckReport) -> None:
    sets = s.execute(select(ProfileSet.id, ProfileSet.name).order_by(ProfileSet.name)).all()
    for set_id, name in sets:
        stored = {
            (c, d, t): (q, n)
            for c, d, t, q, n in s.execute(
                select(Profile.problem_class, Profile.process, Profile.budget_ms, Profile.q, Profile.count)
                .where(Profile.set_id == set_id)
            )
        }
        base, watermark, origin = _set_start(s, set_id)
        runs = dict(
            s.execute(select(Run.id, Run.config_json).where(Run.learn.is_(True), Run.profile_set == name)).all()
        )
        alphas = {rid: _alpha_of(cfg) for rid, cfg in runs.items()}
        straddling = _straddling_run(s, runs, watermark)
        if straddling is not None:
            report.skipped_sets.append(name)
            report.notes.append(
                f"profile set {name!r} not checked: {origin} happened while run {straddling} was learning into it"
            )
            continue
        try:
            replay = _replayed(s, base, runs, alphas, watermark)
        except ValueError as exc:
            report.violations.append(f"profile set {name!r}: its samples cannot be replayed ({exc})")
            continue
        mismatch = _profile_mismatch(name, stored, {k: (p.q, p.count) for k, p in replay}, origin)
        if mismatch is not None:
            report.violations.append(mismatch)
        else:
            report.checked_sets.append(name)
    report.counts["profile_sets"] = len(sets)
    report.counts["profile_sets_checked"] = len(report.checked_sets)
