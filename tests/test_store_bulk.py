"""Samples written in bulk (delibctl/store/bulk.py) are the rows the store was given, on both
databases: COPY on PostgreSQL stores exactly what executemany stores on SQLite, bit for bit,
in the same order and under the same ids. Skipped without a PostgreSQL server (conftest.py)."""

from __future__ import annotations

import dataclasses
import logging
import struct
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import text

from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.store import Store, StoreError
from delibctl.store.fingerprint import canonical, fingerprint
from delibctl.trial import Sample, TrialResult

# Edge values of each float column: zeros of both signs (an error of 0.0 is a reward of -0.0),
# the smallest subnormal and normal doubles, the largest, and values with no short decimal.
# NaN and +-inf never reach the rows: save_trials refuses them (test_store.py).
EDGES = (0.0, -0.0, 5e-324, 2.2250738585072014e-308, 0.1 + 0.2, 1 / 3, 1.7976931348623157e308, 123456.789)
PROPENSITIES = (None, 1.0, 1 / 7, 5e-324, 0.0)  # None: an arm scored without acting
SAMPLE_SQL = ("SELECT id, trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, wall_ms, "
              "exploration, acted, propensity FROM samples ORDER BY id")
TRIAL_SQL = ("SELECT id, run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, cycles, "
             "touched, goal_bound, reachable FROM trials ORDER BY id")


def edge_trial(seed: int, n: int) -> TrialResult:
    samples = tuple(
        Sample(k, (seed + k) % 72, ("binary", "qualitative", "quantitative")[k % 3], (20.0, 1 / 3)[k % 2],
               EDGES[k % len(EDGES)], EDGES[(k + 3) % len(EDGES)], EDGES[(k + 5) % len(EDGES)], k % 2 == 0,
               k % 3 == 1, PROPENSITIES[k % len(PROPENSITIES)])
        for k in range(n)
    )
    return TrialResult(seed=2**62 + seed, outcome=("intercepted", "goal", "missed")[seed % 3],
                       duration_s=EDGES[seed % len(EDGES)], steps=200 * n, extra_steps=seed, modelled_ms=-0.0,
                       cycles=(), samples=samples, touched=seed % 2 == 0,
                       goal_bound=(None, True, False)[seed % 3], reachable=(None, True)[seed % 2])


def write_everything(url: str) -> Store:
    """The same calls on any store: batches of several sizes, a refused duplicate, a learning call."""
    store = Store.open(url, create=True)
    run = store.create_run(name="r", kind="train", selector="random", process=None, profile_set=None, learn=False,
                           config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=9)
    store.save_trials(run, [(0, edge_trial(0, 17)), (1, edge_trial(1, 1)), (2, edge_trial(2, 0))], None, None, None)
    with pytest.raises(StoreError, match="already has trial 1 stored"):
        store.save_trials(run, [(3, edge_trial(3, 5)), (1, edge_trial(1, 5))], None, None, None)
    table = ProfileTable({(3, "binary", 1 / 3): ProcessProfile(-0.0, 2), (0, "qualitative", 20.0): ProcessProfile(0.1, 1)})
    store.save_trials(run, [(4, edge_trial(4, 40))], "p", table, 0.1)
    store.save_trials(run, [(k, edge_trial(k, k + 2)) for k in range(5, 9)], None, None, None)
    return store


def rows(store: Store, sql: str) -> list[tuple[Any, ...]]:
    with store._engine.connect() as conn:
        return [tuple(r) for r in conn.execute(text(sql))]


def bits(row: tuple[Any, ...]) -> tuple[Any, ...]:
    """A row with each float as its 8 bytes: -0.0 and 0.0 differ, as every other pair of doubles."""
    return tuple(struct.pack("<d", v) if isinstance(v, float) else v for v in row)


def given_samples() -> list[tuple[Any, ...]]:
    """The sample rows write_everything gives save_trials, in order, with the ids a fresh store
    gives them (the refused batch is refused before any insert, so it takes no ids)."""
    trials = [0, 1, 2, 4, 5, 6, 7, 8]
    sizes = {0: 17, 1: 1, 2: 0, 4: 40} | {k: k + 2 for k in range(5, 9)}
    out: list[tuple[Any, ...]] = []
    for tid, k in enumerate(trials, start=1):
        for x in edge_trial(k, sizes[k]).samples:
            out.append((tid, x.cycle, x.problem_class, x.process, x.budget_ms, x.error, -x.error, x.modelled_ms,
                        x.wall_ms, x.exploration, x.acted, x.propensity))
    return [(i, *r) for i, r in enumerate(out, start=1)]


def test_postgresql_copy_stores_exactly_what_sqlite_executemany_stores(postgres_url: str, tmp_path: Path) -> None:
    lite = write_everything(f"sqlite:///{tmp_path / 'd.db'}")
    pg = write_everything(postgres_url)
    try:
        # PostgreSQL keeps every double, -0.0 included: the rows are the given values bit for
        # bit, under the ids a fresh store gives them, in the order they were given.
        pg_samples = rows(pg, SAMPLE_SQL)
        assert [bits(r) for r in pg_samples] == [bits(r) for r in given_samples()]
        # SQLite: the same rows and ids, -0.0 read back as 0.0 (its documented limit), booleans as 0/1.
        lite_samples = rows(lite, SAMPLE_SQL)
        assert [bits(tuple(map(canonical, r))) for r in lite_samples] == [
            bits(tuple(map(canonical, r))) for r in pg_samples]
        lite_trials, pg_trials = rows(lite, TRIAL_SQL), rows(pg, TRIAL_SQL)
        assert [r[0] for r in pg_trials] == list(range(1, 9))
        assert [bits(tuple(map(canonical, r))) for r in lite_trials] == [
            bits(tuple(map(canonical, r))) for r in pg_trials]
        assert lite.stored_results() == pg.stored_results()
        assert fingerprint(lite.stored_results()) == fingerprint(pg.stored_results())
    finally:
        lite.close()
        pg.close()


def test_a_copy_the_server_refuses_is_one_line_and_writes_nothing(postgres_url: str) -> None:
    """A sample the server rejects mid-COPY (a process name beyond its VARCHAR(40)) fails the
    whole call in one line, with none of its trials stored, and the store writes on afterwards."""
    with Store.open(postgres_url, create=True) as store:
        run = store.create_run(name="r", kind="evaluate", selector="random", process=None, profile_set=None,
                               learn=False, config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=3)
        good = edge_trial(0, 5)
        bad = edge_trial(1, 5)
        bad = dataclasses.replace(
            bad, samples=(*bad.samples[:3], Sample(9, 0, "p" * 41, 20.0, 0.5, 1.0, 1.0, False, True, 1.0)))
        with pytest.raises(StoreError) as exc:
            store.save_trials(run, [(0, good), (1, bad)], None, None, None)
        assert len(str(exc.value).splitlines()) == 1 and "character varying(40)" in str(exc.value)
        assert store.done_trial_indices(run) == set() and rows(store, SAMPLE_SQL) == []
        store.save_trials(run, [(0, good)], None, None, None)
        assert store.done_trial_indices(run) == {0} and len(rows(store, SAMPLE_SQL)) == 5


def test_a_connection_lost_mid_copy_is_one_line_writes_nothing_and_the_store_writes_on(
    postgres_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    """The server ends the connection while the samples stream in (pg_terminate_backend, as a
    restart would): one line that says so, nothing of the call stored, no second line logged by
    psycopg about the COPY it could not end, and the next call gets a new connection."""
    from sqlalchemy import create_engine

    trials = [(k, edge_trial(k, 2000)) for k in range(40)]  # 80,000 samples: a COPY of a good second
    with Store.open(postgres_url, create=True) as store:
        run = store.create_run(name="r", kind="evaluate", selector="random", process=None, profile_set=None,
                               learn=False, config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=40)
        killer = create_engine(postgres_url, isolation_level="AUTOCOMMIT")
        killed: list[int] = []

        def kill() -> None:
            with killer.connect() as conn:
                deadline = time.monotonic() + 60
                while not killed and time.monotonic() < deadline:
                    killed.extend(pid for (pid,) in conn.exec_driver_sql(
                        "SELECT pid FROM pg_stat_activity WHERE datname = current_database() AND "
                        "state = 'active' AND query LIKE 'COPY samples%%' AND pg_terminate_backend(pid)"))
                    time.sleep(0.002)

        thread = threading.Thread(target=kill)
        thread.start()
        try:
            with caplog.at_level(logging.WARNING, logger="psycopg"), pytest.raises(StoreError) as exc:
                store.save_trials(run, trials, None, None, None)
        finally:
            thread.join()
            killer.dispose()
        assert killed, "the COPY ended before it could be interrupted"
        assert len(str(exc.value).splitlines()) == 1 and str(exc.value).startswith("lost the connection to")
        assert [r.getMessage() for r in caplog.records if r.name.startswith("psycopg")] == []
        assert store.done_trial_indices(run) == set()
        store.save_trials(run, trials[:1], None, None, None)
        assert store.done_trial_indices(run) == {0} and len(rows(store, SAMPLE_SQL)) == 2000
