"""Samples stored per second: Store.save_trials against raw sqlite3 executemany, same schema.

Both write the same trials and samples into fresh databases built by the store's migrations,
with the same SQLite settings (WAL, synchronous=NORMAL) and one transaction per batch, so the
ratio is what the store's layers (SQLAlchemy, dict rows, the duplicate check) cost. A third row
shows training's real call: one trial per call, plus the whole profile table (504 rows) saved
with it.

With a PostgreSQL server (``--postgres URL`` or ``$DELIBCTL_TEST_POSTGRES``, a URL of a database
the user may run CREATE DATABASE from) the same trials are also written there, each side into a
fresh database of its own built by the store's migrations: Store.save_trials against raw
psycopg ``executemany`` and against raw ``COPY ... FROM STDIN (FORMAT BINARY)`` of the same
rows (every column the store writes), one transaction per batch on every side.

    PYTHONPATH=. python benchmarks/bench_store.py [--trials 400] [--cycles 60] [--batch 10] [--postgres URL]
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProfileTable
from delibctl.store import Store
from delibctl.trial import Sample, TrialResult

PROCESSES = ("binary", "qualitative", "quantitative")
BUDGETS = (20.0, 40.0, 60.0)
Trials = list[tuple[int, TrialResult]]

TRIAL_SQL = (
    "INSERT INTO trials (run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, "
    "cycles) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
SAMPLE_SQL = (
    "INSERT INTO samples (trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, "
    "wall_ms, exploration, acted) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)


def make_trials(n: int, cycles: int) -> Trials:
    out = []
    for i in range(n):
        samples = tuple(
            Sample(k, (i + k) % 72, PROCESSES[k % 3], b, 0.001 * ((i * 31 + k * 7) % 997) + j, b, 0.05 * j,
                   k % 5 == 0, j == 2)
            for k in range(cycles)
            for j, b in enumerate(BUDGETS)
        )
        result = TrialResult(i * 7919, "intercepted", cycles * 0.2, cycles * 200, 0, 60.0 * cycles, (), samples)
        out.append((i, result))
    return out


def full_table() -> ProfileTable:
    """72 classes x 7 arms: the largest table training saves with every trial."""
    table = ProfileTable()
    arms = [(d, t) for d in PROCESSES for t in (10.0, 20.0, 30.0)][:7]
    for c in range(72):
        for d, t in arms:
            table.learn(c, d, t, 0.01 * c + t / 1000, 0.1)
    return table


def new_run(folder: Path, name: str) -> tuple[Path, Store, int]:
    path = folder / name
    store = Store.open(f"sqlite:///{path}", create=True)
    run = store.create_run(
        name="bench", kind="train", selector="random", process=None, profile_set=None, learn=False,
        config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=0,
    )
    return path, store, run


def timed_saves(store: Store, run: int, trials: Trials, batch: int) -> float:
    """Seconds for ``Store.save_trials`` of ``trials``, ``batch`` to a transaction; closes the store."""
    started = time.perf_counter()
    for k in range(0, len(trials), batch):
        store.save_trials(run, trials[k : k + batch], None, None, None)
    elapsed = time.perf_counter() - started
    store.close()
    return elapsed


def bench_store(folder: Path, trials: Trials, batch: int) -> float:
    _, store, run = new_run(folder, "store.db")
    return timed_saves(store, run, trials, batch)


def bench_store_training(folder: Path, trials: Trials, _batch: int) -> float:
    _, store, run = new_run(folder, "train.db")
    table = full_table()
    started = time.perf_counter()
    for item in trials:
        store.save_trials(run, [item], "default", table, 0.1)
    elapsed = time.perf_counter() - started
    store.close()
    return elapsed


def bench_raw(folder: Path, trials: Trials, batch: int) -> float:
    path, store, run = new_run(folder, "raw.db")
    store.close()
    con = sqlite3.connect(path, isolation_level=None)
    for pragma in ("journal_mode = WAL", "synchronous = NORMAL", "foreign_keys = ON", "busy_timeout = 10000"):
        con.execute(f"PRAGMA {pragma}")
    started = time.perf_counter()
    for k in range(0, len(trials), batch):
        con.execute("BEGIN IMMEDIATE")
        rows = []
        for i, r in trials[k : k + batch]:
            trial = (run, i, r.seed, r.outcome, r.duration_s, r.steps, r.extra_steps, r.modelled_ms, len(r.cycles))
            tid = con.execute(TRIAL_SQL, trial).lastrowid
            rows.extend(
                (tid, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, -s.error, s.modelled_ms,
                 s.wall_ms, s.exploration, s.acted)
                for s in r.samples
            )
        con.executemany(SAMPLE_SQL, rows)
        con.execute("COMMIT")
    elapsed = time.perf_counter() - started
    con.close()
    return elapsed


# --------------------------------------------------------------------------- PostgreSQL

POSTGRES_ENV = "DELIBCTL_TEST_POSTGRES"
NO_POSTGRES = f"skipped: no PostgreSQL (set {POSTGRES_ENV} or --postgres)"
# Every column the store writes, so the raw sides carry the same bytes per row.
PG_TRIAL_SQL = (
    "INSERT INTO trials (run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, "
    "cycles, touched, goal_bound, reachable) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s) RETURNING id"
)
PG_SAMPLE_COLUMNS = ("trial_id", "cycle", "problem_class", "process", "budget_ms", "error", "reward", "modelled_ms",
                     "wall_ms", "exploration", "acted", "propensity")
PG_SAMPLE_SQL = (f"INSERT INTO samples ({', '.join(PG_SAMPLE_COLUMNS)}) "
                 f"VALUES ({', '.join('%s' for _ in PG_SAMPLE_COLUMNS)})")
PG_SAMPLE_COPY = f"COPY samples ({', '.join(PG_SAMPLE_COLUMNS)}) FROM STDIN (FORMAT BINARY)"
PG_SAMPLE_TYPES = ("int4", "int4", "int4", "varchar", "float8", "float8", "float8", "float8", "float8", "bool",
                   "bool", "float8")


def postgres_server(given: str | None) -> str | None:
    """The server URL: ``given``, else ``$DELIBCTL_TEST_POSTGRES``, else None (skip)."""
    return given or os.environ.get(POSTGRES_ENV, "").strip() or None


@contextmanager
def pg_database(server: str) -> Iterator[str]:
    """A fresh database on ``server`` at the store's schema head (built outside any timing)."""
    from sqlalchemy import create_engine
    from sqlalchemy.engine import make_url

    name = f"delibctl_bench_{uuid.uuid4().hex[:12]}"
    admin = create_engine(server, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.exec_driver_sql(f'CREATE DATABASE "{name}"')
    try:
        url = make_url(server).set(database=name).render_as_string(hide_password=False)
        Store.open(url, create=True).close()
        yield url
    finally:
        with admin.connect() as conn:
            conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.dispose()


def pg_run(url: str) -> int:
    with Store.open(url, create=True) as store:
        return store.create_run(
            name="bench", kind="train", selector="random", process=None, profile_set=None, learn=False,
            config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=0,
        )


def bench_store_pg(server: str, trials: Trials, batch: int) -> float:
    with pg_database(server) as url:
        run = pg_run(url)
        store = Store.open(url, create=False)
        store.save_trials(run, [], None, None, None)  # connect outside the timing, as the raw sides do
        return timed_saves(store, run, trials, batch)


def _raw_pg(server: str, trials: Trials, batch: int, write_samples: Callable[[Any, list[tuple[Any, ...]]], None]) -> float:
    import psycopg
    from sqlalchemy.engine import make_url

    with pg_database(server) as url:
        run = pg_run(url)
        conninfo = make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)
        with psycopg.connect(conninfo, autocommit=True) as con:
            cur = con.cursor()
            started = time.perf_counter()
            for k in range(0, len(trials), batch):
                part = trials[k : k + batch]
                with con.transaction():
                    cur.executemany(
                        PG_TRIAL_SQL,
                        [(run, i, r.seed, r.outcome, r.duration_s, r.steps, r.extra_steps, r.modelled_ms,
                          len(r.cycles), r.touched, r.goal_bound, r.reachable) for i, r in part],
                        returning=True,
                    )
                    ids = []
                    while True:
                        ids.append(cur.fetchone()[0])  # type: ignore[index]
                        if not cur.nextset():
                            break
                    rows = [
                        (tid, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, -s.error, s.modelled_ms,
                         s.wall_ms, s.exploration, s.acted, s.propensity)
                        for tid, (_, r) in zip(ids, part)
                        for s in r.samples
                    ]
                    write_samples(cur, rows)
            elapsed = time.perf_counter() - started
    return elapsed


def _executemany(cur: Any, rows: list[tuple[Any, ...]]) -> None:
    cur.executemany(PG_SAMPLE_SQL, rows)


def _copy(cur: Any, rows: list[tuple[Any, ...]]) -> None:
    with cur.copy(PG_SAMPLE_COPY) as copy:
        copy.set_types(PG_SAMPLE_TYPES)
        for row in rows:
            copy.write_row(row)


def bench_raw_pg_executemany(server: str, trials: Trials, batch: int) -> float:
    return _raw_pg(server, trials, batch, _executemany)


def bench_raw_pg_copy(server: str, trials: Trials, batch: int) -> float:
    return _raw_pg(server, trials, batch, _copy)


def pg_settings(server: str) -> str:
    """The server's version and the settings that decide its write speed, for the report."""
    from sqlalchemy import create_engine

    engine = create_engine(server)
    with engine.connect() as conn:
        version = conn.exec_driver_sql("SHOW server_version").scalar()
        said = {name: conn.exec_driver_sql(f"SHOW {name}").scalar()
                for name in ("fsync", "synchronous_commit", "wal_level", "shared_buffers")}
    engine.dispose()
    return f"PostgreSQL {version}, " + ", ".join(f"{k}={v}" for k, v in said.items())


PG_METHODS: dict[str, Callable[[str, Trials, int], float]] = {
    "raw psycopg executemany": bench_raw_pg_executemany,
    "raw psycopg COPY (binary)": bench_raw_pg_copy,
    "Store.save_trials (PG)": bench_store_pg,
}


def best_of_pg(server: str, trials: Trials, batch: int, repeat: int) -> dict[str, float]:
    """Best seconds of each PostgreSQL method, the repeats interleaved (a busy moment hits all)."""
    best = dict.fromkeys(PG_METHODS, float("inf"))
    for _ in range(repeat):
        for name, fn in PG_METHODS.items():
            best[name] = min(best[name], fn(server, trials, batch))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--cycles", type=int, default=60)
    ap.add_argument("--batch", type=int, default=10, help="trials per save_trials call / transaction")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many")
    ap.add_argument("--postgres", default=None, help=f"also measure on this PostgreSQL server (default ${POSTGRES_ENV})")
    args = ap.parse_args()
    trials = make_trials(args.trials, args.cycles)
    n = sum(len(r.samples) for _, r in trials)
    methods: dict[str, Callable[[Path, Trials, int], float]] = {
        "raw sqlite3.executemany": bench_raw,
        "Store.save_trials": bench_store,
        "  1 trial/call + profiles": bench_store_training,
    }
    results = {}
    for name, fn in methods.items():
        best = float("inf")
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as d:
                best = min(best, fn(Path(d), trials, args.batch))
        results[name] = best
    raw = results["raw sqlite3.executemany"]
    print(
        f"{args.trials} trials x {args.cycles} cycles x {len(BUDGETS)} budgets = {n} samples; "
        f"{args.batch} trials per transaction; best of {args.repeat}"
    )
    print(f"{'method':<28}{'seconds':>9}{'samples/s':>12}{'time / raw':>12}")
    for name, t in results.items():
        print(f"{name:<28}{t:>9.3f}{n / t:>12,.0f}{t / raw:>12.2f}")
    server = postgres_server(args.postgres)
    if server is None:
        print(NO_POSTGRES)
        return
    pg = best_of_pg(server, trials, args.batch, args.repeat)
    print(f"\n{pg_settings(server)}")
    store = pg["Store.save_trials (PG)"]
    print(f"{'method':<28}{'seconds':>9}{'samples/s':>12}{'store / it':>12}  target >= 0.70")
    for name, t in pg.items():
        share = t / store  # the store's samples/s over this method's
        met = "" if name.startswith("Store") else ("  met" if share >= 0.7 else "  NOT MET")
        print(f"{name:<28}{t:>9.3f}{n / t:>12,.0f}{share:>12.2f}{met}")


if __name__ == "__main__":
    main()
