"""The store against real SQLite files: schema revisions, settings, atomic writes, exact floats."""

from __future__ import annotations

import dataclasses
import itertools
import math
import multiprocessing
import os
import re
import sqlite3
import struct
import subprocess
import sys
import unicodedata
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from faultlib import at_revision
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import create_engine, event, insert

from delibctl.cli.profile_files import (
    csv_sidecar,
    name_from_sidecar,
    profiles_from_text,
    profiles_to_csv,
    profiles_to_json,
)
from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.coordination.provenance import Provenance
from delibctl.deliberation.knowledge import Case, Knowledge
from delibctl.store import Store, StoreError, head_revision, resolve_url, upgrade, versions
from delibctl.store.engine import sqlite_path
from delibctl.store.models import Trial, metadata
from delibctl.trial import CycleRecord, Sample, TrialResult

PROCESSES = ("binary", "qualitative", "quantitative")


# --------------------------------------------------------------------------- builders


def url_of(path: Path) -> str:
    return f"sqlite:///{path}"


def make_trial(
    seed: int,
    n: int = 5,
    *,
    outcome: str = "intercepted",
    floats: tuple[float, float, float, float] | None = None,
) -> TrialResult:
    """A TrialResult with ``n`` cycles and two samples per cycle (no simulation)."""
    samples: list[Sample] = []
    cycles: list[CycleRecord] = []
    for k in range(n):
        cls = (seed + k) % 72
        proc = PROCESSES[k % 3]
        for j, budget in enumerate((20.0, 40.0)):
            error, modelled, wall, _ = floats or (0.01 * (k + 1) + j / 3, budget, 0.1 + k / 7, 0.0)
            samples.append(Sample(k, cls, proc, budget, error, modelled, wall, k % 4 == 0, j == 1))
        cycles.append(
            CycleRecord(
                k, 0.2 * k, cls, proc, 40.0, "coordinated", (1.0, 2.0), (1.1, 2.1), 0.1, 40.0, 0.5, 0, True
            )
        )
    duration = floats[3] if floats else 0.2 * n + 0.013
    return TrialResult(
        seed=seed,
        outcome=outcome,
        duration_s=duration,
        steps=200 * n,
        extra_steps=0,
        modelled_ms=sum(s.modelled_ms for s in samples if s.acted),
        cycles=tuple(cycles),
        samples=tuple(samples),
    )


def learnt_table(n: int = 600) -> ProfileTable:
    table = ProfileTable()
    for i in range(n):
        table.learn(
            i % 72, PROCESSES[i % 3], (10.0, 20.0, 30.0)[(i // 3) % 3], ((i * 7919) % 1000) / 997, 0.1
        )
    return table


def new_run(store: Store, name: str = "t1", **kw: object) -> int:
    """A learning run; each learns into a set of its own (a set has one live learner at a time)."""
    args: dict[str, object] = {
        "name": name,
        "kind": "train",
        "selector": "random",
        "process": "binary",
        "profile_set": f"set-{name}",
        "learn": True,
        "config": DEFAULT.to_dict(),
        "seed": 1,
        "run_index": 0,
        "trials_planned": 10,
    }
    args.update(kw)
    return store.create_run(**args)  # type: ignore[arg-type]


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def one_line(exc: pytest.ExceptionInfo[StoreError]) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


@pytest.fixture
def db(tmp_path: Path) -> Path:
    return tmp_path / "d.db"


@pytest.fixture
def sqlite_store(db: Path):  # type: ignore[no-untyped-def]
    s = Store.open(url_of(db), create=True)
    yield s
    s.close()


@pytest.fixture
def store(store_url: str):  # type: ignore[no-untyped-def]
    """A fresh store on each database delibctl supports (conftest.py: SQLite, PostgreSQL)."""
    s = Store.open(store_url, create=True)
    yield s
    s.close()


def execute(store: Store, sql: str, **params: Any) -> list[tuple[Any, ...]]:
    """Raw SQL on the store's own database, whichever it is (to set up or look behind the API)."""
    from sqlalchemy import text

    with store._engine.begin() as conn:
        result = conn.execute(text(sql), params)
        return [tuple(r) for r in result] if result.returns_rows else []


# --------------------------------------------------------------------------- URLs


def test_resolve_url(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("DELIBCTL_DB", raising=False)
    assert resolve_url(None) == "sqlite:///./delibctl.db"
    monkeypatch.setenv("DELIBCTL_DB", str(tmp_path / "env.db"))
    assert resolve_url(None) == f"sqlite:///{tmp_path / 'env.db'}"
    assert resolve_url("x/y.db") == "sqlite:///x/y.db"
    assert resolve_url("postgresql://u@h/db") == "postgresql://u@h/db"
    monkeypatch.setenv("DELIBCTL_DB", "sqlite:////abs/e.db")
    assert resolve_url(None) == "sqlite:////abs/e.db"


# --------------------------------------------------------------------------- schema and settings


def test_head_revision_constant_is_alembics_head() -> None:
    """Stores at head are recognised without alembic, by this constant: it must name the newest
    migration, or every store would be refused (or an old one taken for current)."""
    assert versions.HEAD_REVISION == versions.alembic_scripts().get_current_head()


def test_a_fresh_sqlite_file_gets_exactly_the_schema_the_migrations_build(tmp_path: Path) -> None:
    """A new SQLite store is built from the migrations' recorded result (store/fresh_sqlite.py),
    not by running them: it must be the schema, and the rows, that running them leaves. After a
    new migration, DELIBCTL_WRITE_SQLITE_HEAD=1 records the new result (and this then passes)."""
    from delibctl.store import fresh_sqlite

    migrated = create_engine(f"sqlite:///{tmp_path / 'migrated.db'}")
    try:
        with migrated.begin() as conn:
            versions.migrate(conn, "head")
        with migrated.connect() as conn:
            by_migrations = fresh_sqlite.schema_of(conn)
    finally:
        migrated.dispose()
    if os.environ.get("DELIBCTL_WRITE_SQLITE_HEAD") == "1":
        target = Path(fresh_sqlite.__file__).with_name("sqlite_head.py")
        target.write_text(fresh_sqlite.module_text(head_revision(), *by_migrations), encoding="utf-8")
        pytest.skip(f"wrote {target}")
    assert fresh_sqlite.available(head_revision()), "sqlite_head.py records another revision than the head"
    with Store.open(url_of(tmp_path / "fresh.db"), create=True) as s:
        assert s.revision == head_revision()
    replayed = create_engine(f"sqlite:///{tmp_path / 'fresh.db'}")
    try:
        with replayed.connect() as conn:
            assert fresh_sqlite.schema_of(conn) == by_migrations
    finally:
        replayed.dispose()
    assert len(by_migrations[0]) > 10 and by_migrations[1]  # tables and indexes; the version row


def opening_loads_alembic(url: str, *, create: bool) -> bool:
    """Whether opening the store at ``url`` in a fresh interpreter imports alembic."""
    code = (
        "import sys\n"
        "from delibctl.store import Store\n"
        f"s = Store.open({url!r}, create={create!r})\n"
        "s.close()\n"
        "print(any(m == 'alembic' or m.startswith('alembic.') for m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() in ("True", "False"), done.stdout
    return done.stdout.strip() == "True"


def test_a_new_sqlite_store_is_made_without_loading_alembic(tmp_path: Path) -> None:
    """Creating a SQLite file needs no migration run, so no alembic (a fifth of a second of a
    user's first command); a PostgreSQL database is still built by the migrations."""
    assert not opening_loads_alembic(url_of(tmp_path / "new.db"), create=True)


def test_opening_a_store_at_head_does_not_load_alembic(db: Path) -> None:
    with Store.open(url_of(db), create=True):
        pass
    assert not opening_loads_alembic(url_of(db), create=False)



def test_fresh_database_is_at_head(db: Path) -> None:
    with Store.open(url_of(db), create=True) as s:
        assert s.revision == head_revision() == "0011"
    con = sqlite3.connect(db)
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    con.close()
    assert "delibctl_schema_version" in tables and "alembic_version" not in tables
    assert {
        "studies",
        "runs",
        "trials",
        "samples",
        "profile_sets",
        "profiles",
        "profile_snapshots",
        "snapshot_entries",
        "knowledge",
    } <= tables


def _schema(path: Path) -> dict[str, object]:
    con = sqlite3.connect(path)
    out: dict[str, object] = {}
    for (table,) in con.execute(
        "SELECT name FROM sqlite_master WHERE type='table' AND name NOT LIKE 'sqlite_%' "
        "AND name != 'delibctl_schema_version'"
    ):
        sql = con.execute("SELECT sql FROM sqlite_master WHERE name=?", (table,)).fetchone()[0]
        indexes = sorted(
            (name, unique, tuple(r[2] for r in con.execute(f"PRAGMA index_info('{name}')")))
            for _, name, unique, *_ in con.execute(f"PRAGMA index_list('{table}')")
        )
        out[table] = (
            con.execute(f"PRAGMA table_info('{table}')").fetchall(),
            indexes,
            # Without SQLite's numbering of a table's keys (the order they were declared in: a
            # column added in place, as revision 0011's runs.source_run_id, declares its key last).
            sorted(r[1:] for r in con.execute(f"PRAGMA foreign_key_list('{table}')").fetchall()),
            sorted(re.findall(r"CONSTRAINT (\w+)", sql)),
        )
    con.close()
    return out


def test_migrations_build_exactly_the_models_schema(tmp_path: Path) -> None:
    Store.open(url_of(tmp_path / "migrated.db"), create=True).close()
    engine = create_engine(url_of(tmp_path / "created.db"))
    metadata.create_all(engine)
    engine.dispose()
    assert _schema(tmp_path / "migrated.db") == _schema(tmp_path / "created.db")
    engine = create_engine(url_of(tmp_path / "migrated.db"))
    with engine.connect() as conn:
        ctx = MigrationContext.configure(
            conn, opts={"compare_type": True, "version_table": "delibctl_schema_version"}
        )
        assert compare_metadata(ctx, metadata) == []
    engine.dispose()


def test_sqlite_settings_are_set_on_every_connection(sqlite_store: Store) -> None:
    store = sqlite_store
    assert store.sqlite_settings() == {
        "journal_mode": "wal",
        "busy_timeout": 10000,
        "foreign_keys": 1,
        "synchronous": 1,
    }
    # ... and foreign keys are enforced, not merely reported.
    with pytest.raises(StoreError, match="FOREIGN KEY"), store._write() as s:
        s.execute(
            insert(Trial),
            [
                {
                    "run_id": 999,
                    "trial_index": 0,
                    "seed": 1,
                    "outcome": "x",
                    "duration_s": 1.0,
                    "steps": 1,
                    "extra_steps": 0,
                    "modelled_ms": 0.0,
                    "cycles": 0,
                }
            ],
        )


def test_writes_take_the_lock_up_front_and_reads_do_not(sqlite_store: Store) -> None:
    store = sqlite_store
    seen: list[str] = []
    event.listen(store._engine, "before_cursor_execute", lambda c, cur, stmt, *a: seen.append(stmt))
    new_run(store)
    assert seen[0] == "BEGIN IMMEDIATE"
    seen.clear()
    store.list_runs()
    assert seen[0] == "BEGIN"


def test_busy_database_is_a_clear_error(db: Path) -> None:
    store = Store.open(url_of(db), create=True, busy_timeout_ms=50)
    other = sqlite3.connect(db, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")
    try:
        assert store.list_runs() == []  # WAL: reading does not wait for the writer
        with pytest.raises(StoreError) as exc:
            new_run(store)
        assert one_line(exc) == "database is busy (another delibctl is writing); retry"
    finally:
        other.execute("ROLLBACK")
        other.close()
        store.close()


def _writer(url: str, name: str, start: Any) -> None:
    start.wait()
    with Store.open(url, create=True) as s:  # both may find the store missing (a new file, an empty database)
        run = new_run(s, name)
        for k in range(0, 40, 2):
            s.save_trials(
                run,
                [(k, make_trial(k, 10)), (k + 1, make_trial(k + 1, 10))],
                "shared",
                learnt_table(k + 5),
                0.1,
            )
        s.set_run_status(run, "completed")


def test_two_processes_writing_at_once_queue_instead_of_failing(store_url: str) -> None:
    """Two machines' worth of writers: on SQLite they queue at the file's lock, on PostgreSQL
    the second building a fresh schema waits for the first's, then both write at once."""
    ctx = multiprocessing.get_context("fork")
    start = ctx.Barrier(2)
    procs = [ctx.Process(target=_writer, args=(store_url, f"w{i}", start)) for i in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0]
    with Store.open(store_url, create=False) as s:
        assert sorted((r.name, r.trials_done, r.status) for r in s.list_runs()) == [
            ("w0", 40, "completed"),
            ("w1", 40, "completed"),
        ]
        assert len(s.samples_for_runs([r.id for r in s.list_runs()])) == 80 * 20
        assert s.load_profiles("shared") == learnt_table(43)  # the last batch written, whole
    path = sqlite_path(store_url)
    if path is not None:
        con = sqlite3.connect(path)
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        con.close()


# --------------------------------------------------------------------------- runs and trials


def test_save_trials_and_read_back(store: Store) -> None:
    run = new_run(store, seed=2**63 - 1)
    trials = [(0, dataclasses.replace(make_trial(2**63 - 1, 4), touched=True, goal_bound=True, reachable=True)),
              (1, dataclasses.replace(make_trial(7, 3, outcome="goal"), goal_bound=True, reachable=False)),
              (2, make_trial(8, 0))]
    table = learnt_table(50)
    store.save_trials(run, trials, "default", table, 0.1)

    assert store.done_trial_indices(run) == {0, 1, 2}
    info = store.get_run("t1")
    assert info == store.get_run(run) == store.get_run(str(run))
    assert (info.trials_done, info.interceptions, info.status, info.seed) == (3, 2, "running", 2**63 - 1)
    assert info.config == DEFAULT.to_dict()
    assert info.package_version and info.heartbeat_at is not None and info.created_at.tzinfo is not None
    assert [r.name for r in store.list_runs()] == ["t1"]

    rows = store.trials_for_runs([run])
    assert [(r.trial_index, r.seed, r.outcome, r.cycles, r.steps) for r in rows] == [
        (i, t.seed, t.outcome, len(t.cycles), t.steps) for i, t in trials
    ]
    assert [r.duration_s for r in rows] == [t.duration_s for _, t in trials]
    assert [(r.touched, r.goal_bound, r.reachable) for r in rows] == [
        (True, True, True), (False, True, False), (False, None, None)]
    samples = store.samples_for_runs([run])
    expected = [(i, x) for i, t in trials for x in t.samples]
    assert len(samples) == len(expected) == 14
    for got, (i, x) in zip(samples, expected):
        assert (
            int(got["trial_index"]),
            int(got["cycle"]),
            int(got["problem_class"]),
            str(got["process"]),
            float(got["budget_ms"]),
            float(got["error"]),
            bool(got["acted"]),
        ) == (i, x.cycle, x.problem_class, x.process, x.budget_ms, x.error, x.acted)
    assert len(store.samples_for_runs([run], acted_only=True)) == 7
    assert len(store.samples_for_runs([])) == 0 and store.trials_for_runs([]) == []
    assert store.load_profiles("default") == table
    assert store.profile_set_names() == [("default", len(table), 50)]


def test_copy_trials_stores_another_runs_trials_as_saved_and_learns_their_samples(store: Store) -> None:
    """What a robustness variant's reused run stores (experiments/reuse.py): the source run's
    trials and samples, every column in their order, and the profiles a simulated save would."""
    source = new_run(store, "src")
    trials = [(i, dataclasses.replace(make_trial(10 + i, 3 + i), touched=i == 1, goal_bound=True, reachable=None))
              for i in range(4)]
    store.save_trials(source, trials, "set-src", ProfileTable(), 0.1)
    start = learnt_table(20)
    simulated, copied = new_run(store, "sim"), new_run(store, "copy")
    expect = start.copy()
    expect.learn_all([(x.problem_class, x.process, x.budget_ms, x.error) for _, t in trials[:3] for x in t.samples], 0.1)
    store.save_trials(simulated, trials[:3], "set-sim", expect, 0.1)
    got = store.copy_trials(source, copied, [2, 0, 1], "set-copy", start, 0.1)
    assert got == expect == store.load_profiles("set-copy") and start == learnt_table(20)  # the table given is not changed

    def rows(run: int) -> list[tuple[Any, ...]]:
        return [(r.trial_index, r.seed, r.outcome, r.duration_s, r.steps, r.cycles, r.touched, r.goal_bound,
                 r.reachable) for r in store.trials_for_runs([run])]

    assert rows(copied) == rows(simulated) and len(rows(copied)) == 3
    cols = ("trial_index", "cycle", "problem_class", "process", "budget_ms", "error", "acted", "modelled_ms")
    assert [tuple(r[c] for c in cols) for r in store.samples_for_runs([copied])] == [
        tuple(r[c] for c in cols) for r in store.samples_for_runs([simulated])]
    with pytest.raises(StoreError) as exc:  # a trial it has: refused, nothing written
        store.copy_trials(source, copied, [3, 1], "set-copy", got, 0.1)
    assert "trial 1" in one_line(exc) and store.done_trial_indices(copied) == {0, 1, 2}
    with pytest.raises(StoreError) as exc:  # one the source lacks
        store.copy_trials(source, copied, [3, 9], None, None, None)
    assert "no trial 9" in one_line(exc) and store.done_trial_indices(copied) == {0, 1, 2}
    assert store.copy_trials(source, copied, [3], None, None, None) is None
    assert store.done_trial_indices(copied) == {0, 1, 2, 3} and store.load_profiles("set-copy") == got


def test_duplicate_trial_index_is_refused_with_nothing_written(store: Store) -> None:
    run = new_run(store)
    first = learnt_table(30)
    store.save_trials(run, [(0, make_trial(1)), (1, make_trial(2))], "default", first, 0.1)
    before = (store.trials_for_runs([run]), len(store.samples_for_runs([run])))

    with pytest.raises(StoreError) as exc:
        store.save_trials(run, [(2, make_trial(3)), (1, make_trial(2))], "default", learnt_table(90), 0.1)
    assert "trial 1" in one_line(exc)
    with pytest.raises(StoreError, match="given twice"):
        store.save_trials(run, [(5, make_trial(3)), (5, make_trial(3))], None, None, None)

    assert (store.trials_for_runs([run]), len(store.samples_for_runs([run]))) == before
    assert store.done_trial_indices(run) == {0, 1}
    assert store.load_profiles("default") == first  # the refused call's profiles were not stored


def test_run_names_are_unique_and_unknown_runs_are_errors(store: Store) -> None:
    new_run(store, "a")
    with pytest.raises(StoreError, match="'a' already exists"):
        new_run(store, "a")
    with pytest.raises(StoreError, match="no run named 'zz'"):
        store.get_run("zz")
    with pytest.raises(StoreError, match="no study named 'nope'"):
        new_run(store, "b", study="nope")
    study = store.create_study(name="s", config=DEFAULT.to_dict(), seed=3)
    assert study > 0
    new_run(store, "c", study="s", run_index=4)
    assert [(r.name, r.study, r.run_index) for r in store.list_runs(study="s")] == [("c", "s", 4)]
    with pytest.raises(StoreError, match="no run with id 999"):
        store.save_trials(999, [(0, make_trial(1))], None, None, None)


def test_a_batchs_queries_read_its_own_runs_rows_and_no_other_batchs(store: Store) -> None:
    """The report's queries over a batch (its runs' ids first, then their rows: issue 15) give
    the batch's trials, samples and per-run sums, whatever another batch beside it holds; a run
    with no trials yet is summed as zeros, a batch of that name that does not exist as empty."""
    store.create_study(name="a", config={}, seed=1)
    store.create_study(name="b", config={}, seed=2)
    kw: dict[str, object] = {"kind": "evaluate", "process": None, "profile_set": None, "learn": False, "config": {},
                             "seed": 1, "trials_planned": 3}
    a1 = store.create_run(name="a/1", selector="coordinated", run_index=1, study="a", **kw)  # type: ignore[arg-type]
    b1 = store.create_run(name="b/1", selector="random", run_index=1, study="b", **kw)  # type: ignore[arg-type]
    store.create_run(name="a/2", selector="coordinated", run_index=2, study="a", **kw)  # type: ignore[arg-type]
    mine = [(0, make_trial(10, 3)), (1, make_trial(11, 2, outcome="goal"))]
    store.save_trials(a1, mine, None, None, None)
    store.save_trials(b1, [(i, make_trial(50 + i, 4)) for i in range(5)], None, None, None)
    assert store.batch_summary("a")["runs"] == [
        {"name": "a/1", "selector": "coordinated", "status": "running", "trials": 2, "intercepted": 1, "goals": 1,
         "modelled_ms": sum(r.modelled_ms for _, r in mine), "physics_steps": sum(r.steps for _, r in mine)},
        {"name": "a/2", "selector": "coordinated", "status": "running", "trials": 0, "intercepted": 0, "goals": 0,
         "modelled_ms": 0.0, "physics_steps": 0}]
    assert store.trial_rows("a") == [(1, i, r.seed, r.outcome, r.modelled_ms, r.touched, r.goal_bound, r.reachable)
                                     for i, r in mine]
    assert store.train_samples("a") == [(i, x.problem_class, x.process, x.budget_ms, x.error)
                                        for i, r in mine for x in r.samples]
    acted: dict[tuple[int, str, float], int] = {}
    for _, r in mine:
        for x in r.samples:
            if x.acted:
                acted[(x.problem_class, x.process, x.budget_ms)] = acted.get((x.problem_class, x.process, x.budget_ms), 0) + 1
    assert sorted(store.choice_counts("a")) == sorted((c, d, t, n) for (c, d, t), n in acted.items())
    for read in (store.trial_rows, store.train_samples, store.choice_counts):
        assert read("nope") == []
    assert store.batch_summary("nope") == {"batch": "nope", "runs": []}


def test_one_live_learner_per_profile_set(store: Store) -> None:
    """create_run and a resume (status back to running) refuse a second live learner of a set,
    in the same write transaction as the change, so two processes cannot both pass."""
    a = new_run(store, "a", profile_set="s")
    with pytest.raises(StoreError, match=r"profile set 's' is being learnt into by run 'a' \(last heard from 0 s ago\)"):
        new_run(store, "b", profile_set="s")
    with pytest.raises(StoreError, match="being learnt into by run 'a'"):
        store.check_no_other_learner("s", "another batch")
    new_run(store, "reader", profile_set="s", learn=False)  # reading the set is not learning
    new_run(store, "elsewhere", profile_set="t")
    assert [r.name for r in store.list_runs()] == ["a", "reader", "elsewhere"]  # nothing half-made
    store.set_run_status(a, "interrupted")  # its process stopped: the set is free
    b = new_run(store, "b", profile_set="s")
    with pytest.raises(StoreError, match="being learnt into by run 'b'"):
        store.set_run_status(a, "running")  # resuming a while b learns
    store.set_run_status(b, "running")  # b itself goes on
    store.stale_after_s = 0.0  # b's heartbeat counts as dead at once
    store.set_run_status(a, "running")


def test_a_set_being_learnt_into_is_neither_reset_nor_imported_over(store: Store) -> None:
    """The learner's next commit writes the whole set as it learnt it, so a reset or an import
    during a live run would be silently undone: both are refused, naming the run, with nothing
    changed; a reader of the set does not hold it, and a stale learner frees it."""
    learnt = learnt_table()
    a = new_run(store, "a", profile_set="s")
    store.save_trials(a, [(0, make_trial(1))], "s", learnt, 0.1)
    new_run(store, "reader", profile_set="r", learn=False)
    store.ensure_profile_set("r")
    store.reset_profiles("r")  # only read: free
    for action, call in (("reset", lambda: store.reset_profiles("s")),
                         ("import into", lambda: store.replace_profiles("s", learnt_table(7))),
                         ("reset", lambda: store.check_not_learnt_into("s", "reset"))):
        with pytest.raises(StoreError) as exc:
            call()
        assert re.fullmatch(
            rf"cannot {action} profile set 's': run 'a' is learning into it \(last heard from \d+ s ago\) and its "
            rf"next commit would undo the {action.split()[0]}; wait for it to finish, or if its process died, retry "
            r"in \d+ s, when it counts as stale \(no heartbeat for 120 s, \$DELIBCTL_STALE_S\)", one_line(exc))
    assert store.load_profiles("s") == learnt
    store.stale_after_s = 0.0  # a's heartbeat counts as dead at once: the set is free
    store.reset_profiles("s")
    assert len(store.load_profiles("s")) == 0
    store.stale_after_s = 120.0
    store.set_run_status(a, "completed")
    store.replace_profiles("s", learnt)
    assert store.load_profiles("s") == learnt


def test_a_missing_set_is_said_with_the_sets_there_are(store: Store) -> None:
    from delibctl.store.rows import no_profile_set

    assert str(no_profile_set("nope", [])) == (
        "no profile set named 'nope' (this store has no profile sets yet; train one with `delibctl train --profiles nope`)")
    assert str(no_profile_set("it's", ["default", "paper-s1", "semi;colon,comma", " padded "])) == (
        "no profile set named \"it's\" (sets in this store: default, paper-s1, 'semi;colon,comma', ' padded '; "
        "train one with `delibctl train --profiles 'it'\"'\"'s'`)")
    many = str(no_profile_set("x", [f"s{k:02d}" for k in range(13)]))
    assert "s00, s01, s02, s03, s04, s05, s06, s07, s08, s09, and 3 more (`delibctl profiles list`);" in many
    with pytest.raises(StoreError, match=re.escape(str(no_profile_set("x", [])))):
        store.require_profile_set("x")
    store.ensure_profile_set("y")
    store.require_profile_set("y")


def test_status_heartbeat_and_stale_runs(store: Store) -> None:
    old, fresh = new_run(store, "old"), new_run(store, "fresh")
    store.set_run_status(fresh, "completed")
    new_run(store, "alive")
    execute(store, "UPDATE runs SET heartbeat_at = '2000-01-01 00:00:00.000000' WHERE id IN (:a, :b)", a=old, b=fresh)
    assert store.mark_stale_runs(60.0) == ["old"]  # 'fresh' is completed, 'alive' beats
    assert [(r.name, r.status) for r in store.list_runs()] == [
        ("old", "interrupted"),
        ("fresh", "completed"),
        ("alive", "running"),
    ]
    store.heartbeat(old)
    with pytest.raises(ValueError):
        store.set_run_status(old, "done")


# --------------------------------------------------------------------------- exact floats

finite = st.floats(allow_nan=False, allow_infinity=False)
# Every finite double round-trips; NaN and +-inf are refused before they are stored (below).
anyfloat = finite


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(error=anyfloat, modelled=anyfloat, wall=anyfloat, duration=anyfloat, q=finite, budget=finite)
def test_every_float_round_trips_exactly(
    store: Store,
    error: float,
    modelled: float,
    wall: float,
    duration: float,
    q: float,
    budget: float,
) -> None:
    # SQLite stores -0.0 as 0.0 (see test_negative_zero_is_stored_as_zero); every other value exactly.
    error, modelled, wall, duration, q, budget = (
        x + 0.0 for x in (error, modelled, wall, duration, q, budget)
    )
    run = new_run(store, f"f{next(_names)}", config={"x": q, "y": [budget]})
    trial = make_trial(5, 1, floats=(error, modelled, wall, duration))
    table = ProfileTable({(3, "binary", budget): ProcessProfile(q, 2)})
    store.save_trials(run, [(0, trial)], f"set{run}", table, 0.1)
    store.snapshot_profiles(f"set{run}", "after 1", run, 1, table)

    (row,) = store.trials_for_runs([run])
    got = store.samples_for_runs([run])
    assert bits(row.duration_s) == bits(duration) and bits(row.modelled_ms) == bits(trial.modelled_ms)
    assert [bits(float(x)) for x in got["error"]] == [bits(error)] * 2
    ((key, entry),) = list(store.load_profiles(f"set{run}"))
    assert bits(key[2]) == bits(budget) and bits(entry.q) == bits(q)
    ((_, _, snap),) = store.load_snapshots(f"set{run}")
    assert snap == table and bits(next(iter(snap))[1].q) == bits(q)
    info = store.get_run(run)
    assert bits(info.config["x"]) == bits(q) and bits(info.config["y"][0]) == bits(budget)
    stored = execute(
        store,
        "SELECT s.modelled_ms, s.wall_ms, s.reward FROM samples s JOIN trials t ON s.trial_id = t.id WHERE t.run_id = :r",
        r=run,
    )
    assert {tuple(map(bits, r[:2])) for r in stored} == {(bits(modelled), bits(wall))}
    assert {r[2] for r in stored} == {-error}


_names = itertools.count()


def test_negative_zero_is_stored_as_zero(store: Store) -> None:
    """A documented SQLite limit: REAL -0.0 comes back as 0.0 (equal under ==)."""
    run = new_run(store)
    store.save_trials(run, [(0, make_trial(1, 1, floats=(-0.0, 1.0, 1.0, 1.0)))], None, None, None)
    assert [float(x) for x in store.samples_for_runs([run])["error"]] == [0.0, 0.0]


def test_nan_is_refused(store: Store) -> None:
    run = new_run(store)
    with pytest.raises(StoreError, match="NaN"):
        store.save_trials(run, [(0, make_trial(1, 1, floats=(math.nan, 1.0, 1.0, 1.0)))], None, None, None)
    assert store.done_trial_indices(run) == set()
    with pytest.raises(StoreError, match="q=nan"):
        store.replace_profiles("p", ProfileTable({(0, "binary", 1.0): ProcessProfile(math.nan, 0)}))


@pytest.mark.parametrize("slot", range(4))
@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_non_finite_trial_numbers_are_refused_with_nothing_written(store: Store, slot: int, bad: float) -> None:
    run = new_run(store)
    floats = [0.1, 20.0, 0.3, 1.0]
    floats[slot] = bad
    with pytest.raises(StoreError) as exc:
        store.save_trials(run, [(0, make_trial(1, 3, floats=tuple(floats)))], "p", learnt_table(10), 0.1)  # type: ignore[arg-type]
    assert "refusing to store a NaN or infinite number" in one_line(exc)
    assert store.done_trial_indices(run) == set() and store.profile_set_names() == []


# --------------------------------------------------------------------------- profiles


def test_profile_export_reset_import_is_exact(store: Store) -> None:
    run = new_run(store)
    table = learnt_table()
    store.save_trials(run, [(0, make_trial(1))], "default", table, 0.1)
    stored = store.load_profiles("default")
    as_json, as_csv = profiles_to_json("default", stored), profiles_to_csv(stored)

    store.reset_profiles("default")
    assert len(store.load_profiles("default")) == 0
    assert store.trials_for_runs([run])  # runs and samples stay

    for text in (as_json, as_csv):
        name, imported = profiles_from_text(text)
        assert name == ("default" if text is as_json else None) and imported == table  # a CSV's name is its sidecar's
        store.replace_profiles("default", imported)
        again = store.load_profiles("default")
        assert again == table
        assert profiles_to_json("default", again) == as_json
        assert profiles_to_csv(again) == as_csv


_names_ok = st.text(min_size=1, max_size=12).filter(
    lambda n: n.strip() != "" and not any(unicodedata.category(ch) in ("Cc", "Zl", "Zp") for ch in n)
)  # what the CLI accepts as a name


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    entries=st.dictionaries(
        st.tuples(st.integers(0, 71), st.sampled_from(PROCESSES), finite.filter(lambda b: b >= 0).map(lambda b: b + 0.0)),
        st.tuples(finite.map(lambda q: q + 0.0), st.integers(0, 2**62)),
        max_size=12,
    ),
    name=_names_ok,
)
def test_export_import_is_lossless_for_any_finite_table(store: Store, entries: dict, name: str) -> None:  # type: ignore[type-arg]
    """Any table of finite numbers, any legal name: export -> import (-> store -> export) is exact.

    The counts column is an INTEGER: 64-bit on SQLite, 32-bit on PostgreSQL (a BIGINT would
    need a schema revision), so there they are drawn below 2**31 and one above is refused."""
    if store._engine.dialect.name == "postgresql":
        entries = {k: (q, n % 2**31) for k, (q, n) in entries.items()}
    table = ProfileTable({k: ProcessProfile(q, n) for k, (q, n) in entries.items()})
    for export in (profiles_to_json, lambda _name, t: profiles_to_csv(t)):
        text = export(name, table)
        got_name, got = profiles_from_text(text)
        assert got_name == (name if export is profiles_to_json else None) and got == table
        assert [bits(p.q) for _, p in got] == [bits(p.q) for _, p in table]
        store.replace_profiles(name, got)
        assert export(name, store.load_profiles(name)) == text
    csv_text = profiles_to_csv(table)
    assert name_from_sidecar(csv_sidecar(name, csv_text), csv_text) == name


def test_a_count_beyond_the_column_is_refused_in_one_line(store: Store) -> None:
    """What each database's INTEGER holds (64-bit on SQLite, 32-bit on PostgreSQL) is stored,
    and one more is a one-line error with nothing written."""
    big = 2**63 - 1 if store._engine.dialect.name == "sqlite" else 2**31 - 1
    store.replace_profiles("p", ProfileTable({(0, "binary", 1.0): ProcessProfile(0.5, big)}))
    assert store.load_profiles("p").get((0, "binary", 1.0)).count == big
    with pytest.raises(StoreError) as exc:
        store.replace_profiles("p", ProfileTable({(0, "binary", 1.0): ProcessProfile(0.5, big + 1)}))
    assert re.search(r"too large for its column|does not fit in a signed 64-bit integer", one_line(exc))
    assert store.load_profiles("p").get((0, "binary", 1.0)).count == big


def test_export_is_sorted_and_import_rejects_bad_rows() -> None:
    table = ProfileTable(
        {(1, "qualitative", 20.0): ProcessProfile(0.1, 1), (0, "binary", 10.0): ProcessProfile(0.2, 3)}
    )
    csv_text = profiles_to_csv(table)
    assert csv_text == "problem_class,process,budget_ms,q,count\n0,binary,10.0,0.2,3\n1,qualitative,20.0,0.1,1\n"
    assert profiles_from_text(csv_text) == (None, table)
    assert profiles_from_text("# profile_set=s\n" + csv_text) == ("s", table)  # as delibctl wrote it before issue 11
    header = "problem_class,process,budget_ms,q,count\n"
    bad = {
        header + "0,binary,10.0,nan,3\n": "line 2: q: must be finite",
        header + "0,binary,10.0,0.1,3\n0,binary,10.0,inf,1\n": "line 3: q: must be finite",
        header + "x,binary,10.0,0.1,3\n": "line 2: problem_class",
        header + "0,binary,10.0,0.1\n": "line 2: expected 5 fields",
        header + "0,binary,10.0,0.1,3\n0,binary,10.0,0.1,3\n": "line 3: duplicate",
        header + "0,binary,10.0,0.1,-1\n": "line 2: count",
        "problem_class,process,q\n": "line 1: header",
        '{"format": "delibctl-profiles/1", "rows": [[0, "binary", 10.0, Infinity, 1]]}': "q:",
        '{"format": "delibctl-profiles/1", "rows": [[0, "binary", 10.0, NaN, 1]]}': "q:",
        '{"format": "delibctl-profiles/1", "rows": [[0, "binary", "ten", 0.1, 1]]}': "row 1: budget_ms",
        '{"format": "delibctl-profiles/1", "rows": [[0, "binary", 10.0, 1e999, 1]]}': "row 1: q: must be finite",
        '{"format": "other", "rows": []}': "format",
        '{"format": "delibctl-profiles/1", "rows": [\n[0, 1,]': "line 2: not valid JSON",
    }
    for text, message in bad.items():
        with pytest.raises(ValueError, match=re.escape(message)):
            profiles_from_text(text)
    with pytest.raises(ValueError, match="finite"):
        profiles_to_json("s", ProfileTable({(0, "binary", 1.0): ProcessProfile(math.inf, 1)}))


def test_profile_sets_and_snapshots(store: Store) -> None:
    with pytest.raises(StoreError) as exc:
        store.load_profiles("x")
    assert one_line(exc) == (
        "no profile set named 'x' (this store has no profile sets yet; train one with `delibctl train --profiles x`)")
    store.ensure_profile_set("b", Provenance(alpha=0.1), learning=True)
    store.ensure_profile_set("a")
    with pytest.raises(StoreError, match=re.escape(
            "no profile set named 'x' (sets in this store: a, b; train one with `delibctl train --profiles x`)")):
        store.load_profiles("x")
    run = new_run(store)
    t1, t2 = learnt_table(20), learnt_table(200)
    store.snapshot_profiles("a", "block 1", run, 30, t1)
    store.snapshot_profiles("a", "block 2", None, 60, t2)
    assert store.load_snapshots("a") == [("block 1", 30, t1), ("block 2", 60, t2)]
    assert store.profile_set_names() == [("a", 0, 0), ("b", 0, 0)]
    store.reset_profiles("a")
    assert store.load_snapshots("a") == []


def test_knowledge_is_stored_once(store: Store) -> None:
    k = Knowledge(
        (
            Case((1.0, 2.0), (0.0, 1.0), (0.9, -1.8), "wall"),
            Case((0.1, 0.2), (1.0, 0.0), (-0.1, 0.2), "player"),
        ),
        1,
        2,
        77,
    )
    digest = store.save_knowledge(k)
    assert store.save_knowledge(k) == digest and len(digest) == 64
    assert store.load_knowledge(77) == k and store.load_knowledge(77, digest=digest) == k
    assert store.load_knowledge(78) is None and store.load_knowledge(77, digest="0" * 64) is None


# --------------------------------------------------------------------------- revisions and upgrade


def test_upgrade_from_revision_0001_keeps_the_data(db: Path) -> None:
    at_revision(db, "0001")
    con = sqlite3.connect(db)
    con.execute(
        "INSERT INTO runs (name, kind, selector, learn, config_json, seed, run_index, trials_planned, "
        "package_version, status, created_at, updated_at) VALUES ('old', 'train', 'random', 1, '{}', 9, 0, 3, "
        "'0.0.1', 'completed', '2024-01-01 00:00:00.000000', '2024-01-01 00:00:00.000000')"
    )
    con.execute(
        "INSERT INTO trials (run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, cycles) "
        "VALUES (1, 0, 42, 'intercepted', 1.25, 1250, 0, 80.0, 6)"
    )
    con.execute(
        "INSERT INTO samples (trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, "
        "wall_ms, exploration, acted) VALUES (1, 0, 5, 'binary', 20.0, 0.1, -0.1, 20.0, 0.3, 0, 1)"
    )
    con.commit()
    con.close()

    for create in (False, True):
        with pytest.raises(StoreError) as exc:
            Store.open(url_of(db), create=create)
        assert (
            one_line(exc)
            == "database is at schema revision 0001, this delibctl needs 0011: run `delibctl db upgrade`"
        )

    backup = upgrade(url_of(db))
    assert backup is not None and backup.exists()
    assert re.fullmatch(r"d\.db\.bak-0001-\d{8}T\d{6}Z", backup.name)
    con = sqlite3.connect(backup)
    assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert con.execute("SELECT version_num FROM delibctl_schema_version").fetchall() == [("0001",)]
    assert con.execute("SELECT count(*) FROM samples").fetchone() == (1,)
    con.close()

    with Store.open(url_of(db), create=False) as s:
        assert s.revision == head_revision()
        info = s.get_run("old")
        assert (info.status, info.heartbeat_at, info.trials_done, info.interceptions) == (
            "completed",
            None,
            1,
            1,
        )
        assert float(s.samples_for_runs([info.id])["error"][0]) == 0.1
        assert s.mark_stale_runs(1.0) == []  # a completed run is never stale
    con = sqlite3.connect(db)
    assert "ix_samples_problem_class_process_budget_ms" in {
        r[1] for r in con.execute("PRAGMA index_list('samples')")
    }
    con.close()
    assert upgrade(url_of(db)) is None  # already at head: nothing to do, no second backup
    assert len(list(db.parent.glob("d.db.bak-*"))) == 1


def test_upgrade_from_revision_0003_keeps_trials_and_leaves_their_outcome_facts_unrecorded(db: Path) -> None:
    at_revision(db, "0003")
    con = sqlite3.connect(db)
    con.execute("INSERT INTO studies (name, config_json, seed, status, created_at, updated_at) VALUES "
                "('b', '{}', 1, 'completed', '2024-01-01 00:00:00.000000', '2024-01-01 00:00:00.000000')")
    con.execute(
        "INSERT INTO runs (name, study_id, kind, selector, learn, config_json, seed, run_index, trials_planned, "
        "package_version, status, created_at, updated_at) VALUES ('old', 1, 'evaluate', 'random', 0, '{}', 9, 1, 2, "
        "'0.0.1', 'completed', '2024-01-01 00:00:00.000000', '2024-01-01 00:00:00.000000')"
    )
    con.executemany(
        "INSERT INTO trials (run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, cycles) "
        "VALUES (1, ?, ?, ?, 1.25, 1250, 0, 80.0, 0)", [(0, 42, "intercepted"), (1, 43, "goal")]
    )
    con.commit()
    con.close()
    backup = upgrade(url_of(db))
    assert backup is not None and re.fullmatch(r"d\.db\.bak-0003-\d{8}T\d{6}Z", backup.name)
    with Store.open(url_of(db), create=False) as s:
        assert s.revision == head_revision()
        rows = s.trials_for_runs([s.get_run("old").id])
        assert [(r.trial_index, r.seed, r.outcome, r.touched, r.goal_bound, r.reachable) for r in rows] == [
            (0, 42, "intercepted", None, None, None), (1, 43, "goal", None, None, None)]
        assert s.trial_rows("b") == [(1, 0, 42, "intercepted", 80.0, None, None, None),
                                     (1, 1, 43, "goal", 80.0, None, None, None)]
        # New trials of the upgraded store record them.
        run = s.create_run(name="new", kind="evaluate", selector="random", process=None, profile_set=None,
                           learn=False, config={}, seed=1, run_index=1, trials_planned=1, study="b")
        trial = dataclasses.replace(make_trial(5, 2), touched=True, goal_bound=False, reachable=True)
        s.save_trials(run, [(0, trial)], None, None, None)
        assert [(r.touched, r.goal_bound, r.reachable) for r in s.trials_for_runs([run])] == [(True, False, True)]


def test_newer_unknown_revision_is_refused(db: Path) -> None:
    Store.open(url_of(db), create=True).close()
    con = sqlite3.connect(db)
    con.execute("UPDATE delibctl_schema_version SET version_num = '0099'")
    con.commit()
    con.close()
    message = "database schema revision 0099 is newer than this delibctl knows (head 0011): upgrade delibctl"
    for attempt in (lambda: Store.open(url_of(db), create=False), lambda: upgrade(url_of(db))):
        with pytest.raises(StoreError) as exc:
            attempt()
        assert one_line(exc) == message
    assert list(db.parent.glob("d.db.bak-*")) == []


# --------------------------------------------------------------------------- files that are not databases


def test_missing_file_is_not_created_by_reading(tmp_path: Path) -> None:
    path = tmp_path / "none.db"
    with pytest.raises(StoreError) as exc:
        Store.open(url_of(path), create=False)
    assert one_line(exc) == f"no database at {path} (run a command that writes, e.g. `delibctl train`, first)"
    with pytest.raises(StoreError, match="no database at"):
        upgrade(url_of(path))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(StoreError, match="does not exist"):
        Store.open(url_of(tmp_path / "no" / "dir.db"), create=True)


def test_text_file_directory_and_foreign_sqlite_are_refused(tmp_path: Path) -> None:
    text = tmp_path / "notes.db"
    text.write_text("these are my notes\n" * 20)
    for create in (False, True):
        with pytest.raises(StoreError) as exc:
            Store.open(url_of(text), create=create)
        assert one_line(exc).startswith(f"{text} is not a delibctl database (")
    assert text.read_text() == "these are my notes\n" * 20
    with pytest.raises(StoreError, match="is a directory"):
        Store.open(url_of(tmp_path), create=True)
    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="not a delibctl database \\(no delibctl_schema_version table\\)"):
        Store.open(url_of(other), create=True)


@pytest.mark.parametrize("keep", [0.5, 0.999, 60 / 100_000])
def test_truncated_file_is_refused(tmp_path: Path, keep: float) -> None:
    db = tmp_path / "t.db"
    with Store.open(url_of(db), create=True) as s:
        run = new_run(s)
        s.save_trials(run, [(i, make_trial(i, 20)) for i in range(40)], "default", learnt_table(), 0.1)
    assert not Path(f"{db}-wal").exists()  # closing checkpointed the WAL into the file
    size = db.stat().st_size
    with db.open("r+b") as f:
        f.truncate(max(1, int(size * keep)))
    with pytest.raises(StoreError) as exc, Store.open(url_of(db), create=False) as s:
        s.samples_for_runs([run])
    assert f"{db} is not a delibctl database" in one_line(exc)


def test_read_only_database_reads_but_refuses_writes(db: Path) -> None:
    with Store.open(url_of(db), create=True) as s:
        new_run(s)
    # A read-only open (as a read-only file would be; tests may run as root, where chmod is moot).
    with Store.open(f"sqlite:///file:{db}?mode=ro&uri=true", create=False) as s:
        assert [r.name for r in s.list_runs()] == ["t1"]
        with pytest.raises(StoreError) as exc:
            new_run(s, "t2")
        assert one_line(exc).startswith(f"{db} is read-only: cannot write to it")


def test_a_write_abandoned_by_a_signal_does_not_lock_out_the_cleanup_write(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A signal can land as a write's block ends, before the write's own cleanup runs: its
    transaction then stays open in a suspended generator the interrupt's traceback keeps alive,
    holding SQLite's write lock. The interrupt's cleanup write (run_batch's finished trials and
    run status) must still go through at once, not wait on its own process's lock (a `train`
    outlived SIGTERM by a minute in CI this way). The landing is made deterministic here: the
    write's context exit raises KeyboardInterrupt once, before it resumes the generator."""
    import contextlib

    store = Store.open(url_of(tmp_path / "s.db"), create=True, busy_timeout_ms=500)
    original = contextlib._GeneratorContextManager.__exit__
    landed: list[bool] = []

    def signal_as_the_write_ends(self: Any, *exc: Any) -> Any:
        if not landed and getattr(self.gen, "__name__", "") == "_write":
            landed.append(True)
            raise KeyboardInterrupt
        return original(self, *exc)

    monkeypatch.setattr(contextlib._GeneratorContextManager, "__exit__", signal_as_the_write_ends)
    with pytest.raises(KeyboardInterrupt):
        try:
            store.create_study(name="abandoned", config={}, seed=0)
        except KeyboardInterrupt:
            store.create_study(name="cleanup", config={}, seed=0)  # the traceback alive, as in run_batch
            raise
    assert landed
    monkeypatch.undo()
    names = [s.name for s in store.list_studies()]
    assert "cleanup" in names and "abandoned" not in names  # the abandoned write rolled back, not committed
    store.close()


Frame = Any  # a running frame, as a trace function sees it


def _where(frame: Frame) -> str:
    """Where a frame is, and the calls below it (eight at most)."""
    chain = []
    while frame is not None and len(chain) < 8:
        chain.append(f"{Path(frame.f_code.co_filename).name}:{frame.f_lineno} {frame.f_code.co_name}")
        frame = frame.f_back
    return " < ".join(chain)


Landing = Callable[[int, Frame, str], bool]  # (entries so far, the frame, the SQL SQLite last began)


def _signal_at(landing: Landing, landed: dict[str, Any]) -> Callable[..., Any]:
    """A trace function raising KeyboardInterrupt, once, at the first Python function entry
    ``landing`` chooses (from the entries so far, the frame, and ``landed["sql"]``, the statement
    SQLite last began running, set by the caller): where CPython runs a pending signal's
    handler (a function's or a resumed generator's start; our handler raises Interrupted, a
    KeyboardInterrupt, there). ``landed``: the entries seen, and where it landed (None: not)."""
    landed.update(calls=0, at=None, sql="")

    def trace(frame: Frame, event: str, _arg: Any) -> None:
        landed["calls"] += 1
        if landed["at"] is None and landing(landed["calls"], frame, landed["sql"]):
            landed["at"] = _where(frame)
            raise KeyboardInterrupt
        # function entries only, not their lines

    return trace


class _Commits:
    """A trial commit interrupted by a signal at a chosen landing, then the interrupt's cleanup
    as run_batch writes it (the finished trials, the run's status) with the traceback alive: it
    must go through at once, not wait on its own process's SQLite lock."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.template = tmp_path / "template.db"
        with Store.open(url_of(self.template), create=True) as s:
            self.run = new_run(s)

    def commit(self, store: Store, index: int) -> None:
        store.save_trials(self.run, [(index, make_trial(index, 2))], "set-t1", learnt_table(6), 0.1)

    def swept(self, store: Store) -> None:
        """The write the signal lands in."""
        self.commit(store, 1)

    def interrupt(self, landing: Landing, name: str = "s") -> str | None:
        """Where the signal landed; None: the write ended first. (A raise in a weakref callback or
        a __del__ Python drops, the write then ending as usual: a real signal is raised again
        0.1 s later, see cli/signals.py.)"""
        import shutil

        db = self.tmp_path / f"{name}.db"
        shutil.copy(self.template, db)  # a fresh store: what one landing leaked cannot mask another
        landed: dict[str, Any] = {}
        with Store.open(url_of(db), create=False, busy_timeout_ms=200) as store:
            # (SQLite says each statement it begins running: a landing can be placed after one.
            # Read from no frame's locals: a frame's f_locals would keep its objects alive.)
            event.listen(store._engine, "checkout", lambda raw, *_: raw.set_trace_callback(
                lambda sql: landed.__setitem__("sql", sql)))
            self.commit(store, 0)  # a warm pool, as in a running batch
            sys.settrace(_signal_at(landing, landed))
            try:
                self.swept(store)
            except BaseException:  # noqa: BLE001 - the interrupt, or what SQLAlchemy's cleanup raised over it
                sys.settrace(None)
                assert landed["at"], "an error not made by the signal"
                try:
                    self.commit(store, 2)
                    store.set_run_status(self.run, "interrupted")
                except StoreError as exc:
                    pytest.fail(f"a signal at {landed['at']} locks out the cleanup: {exc}")
                assert {0, 2} <= store.done_trial_indices(self.run), landed["at"]
                assert store.get_run(self.run).status == "interrupted", landed["at"]
            finally:
                sys.settrace(None)
        db.unlink()
        return landed["at"]


def _in(frame: Frame, name: str, caller: str, *above: str) -> bool:
    """Whether ``frame`` runs function ``name``, called by ``caller``, under each of ``above``."""
    if frame.f_code.co_name != name or frame.f_back is None or frame.f_back.f_code.co_name != caller:
        return False
    names, f = set(), frame.f_back.f_back
    while f is not None:
        names.add(f.f_code.co_name)
        f = f.f_back
    return set(above) <= names


TRIAL_INSERT = "INSERT INTO trials"
LANDINGS: dict[str, Landing] = {
    # SQLAlchemy had marked the COMMIT done: the pool skipped its reset (engine.py's checkin
    # rolls back).
    "as the COMMIT begins": lambda _n, f, _sql: _in(f, "_connection_commit_impl", "_do_commit", "save_trials"),
    # The INSERT ... RETURNING run on the cursor, as SQLAlchemy tells its listeners: the
    # connection is invalidated and closed, but the statement alive in a frame keeps the lock
    # (release_statements).
    "as an INSERT has run": lambda _n, f, sql: (_in(f, "executemany", "_exec_single_context", "_insert_trials")
                                               and sql.startswith(TRIAL_INSERT)),
    # Its result made, its rows unread, in the traceback (release_statements).
    "as an INSERT's result is made": lambda _n, f, sql: (_in(f, "__call__", "_execute_clauseelement",
                                                             "_insert_trials") and sql.startswith(TRIAL_INSERT)),
    # The session's state machine mid-change: its close refuses, the connection stays checked
    # out in its transaction (end_abandoned_writes).
    "between the flush and the COMMIT": lambda _n, f, _sql: _in(f, "__exit__", "commit", "_write"),
}


class _Resumes(_Commits):
    """The write the signal lands in is a learning run's resumption (``set_run_status``
    "running": it reads the run, locks its set and looks for a second learner, then updates)."""

    def swept(self, store: Store) -> None:
        store.set_run_status(self.run, "running")


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # a landing Python drops
@pytest.mark.parametrize("landing", list(LANDINGS))
def test_a_signal_landing_in_a_trial_commit_leaves_the_cleanup_writes_free(tmp_path: Path, landing: str) -> None:
    """A SIGTERM lands in a store write; the cleanup run_batch then writes must go through at
    once (a `train` outlived SIGTERM by a minute in CI: its cleanup waited on its own lock).
    Each landing here was found by the full sweep below; it must be reached, or the test says
    SQLAlchemy has changed under it."""
    assert _Commits(tmp_path).interrupt(LANDINGS[landing]), f"the landing {landing!r} was not reached"


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # a landing Python drops
@pytest.mark.parametrize("write", [_Commits, _Resumes], ids=["a trial commit", "a resumption"])
def test_a_signal_landing_anywhere_in_a_write_leaves_the_cleanup_writes_free(tmp_path: Path, write: type[_Commits]) -> None:
    """The same at every Python function entry of the write, one by one (a trial commit about
    2,000 of them, 1.5-2 min; a resumption about 3,200, up to 6 min): how the landings above were found. The
    resumption's found one more: as the columns of a SELECT's result are read (entry 546),
    SQLAlchemy invalidates and closes the connection with the statement alive, keeping the
    write lock (engine.py's close rolls back first). It depends on the state earlier writes of
    the process left (not reached in a fresh one), so it is kept here, not as a landing above."""
    writes = write(tmp_path)
    k = 1
    while writes.interrupt(lambda n, _f, _sql, k=k: n == k, name=str(k)) is not None:  # until past the write's end
        k += 1
    assert k > 500  # the write's whole machinery was swept (SQLAlchemy's included)
