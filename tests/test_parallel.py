"""Parallel runs store exactly what serial runs store, sample for sample.

Trials run in worker processes (``--workers N``) come back in trial order and only the parent
writes the store, so a batch run with any number of workers, committed in any grouping, must
leave identical trials, samples, profiles and profile snapshots (everything but row ids, wall
clock times and timestamps).
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from test_world import without_wall_time  # (the tests' folder is on sys.path, as for faultlib)
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.experiments.execution import chunk_size, make_chunks
from delibctl.experiments.executor import (
    LARGEST_CHUNK,
    SPLIT,
    PoolClosed,
    PoolExecutor,
    SerialExecutor,
)
from delibctl.store import Store
from delibctl.store.fingerprint import RESULT_QUERIES

runner = CliRunner()

def stored(db: Path) -> dict[str, list[tuple]]:  # type: ignore[type-arg]
    with Store.open(f"sqlite:///{db}", create=False) as store:
        return store.stored_results()


def run_all(db: Path, workers: int, config: Path) -> list[dict]:  # type: ignore[type-arg]
    """A small train (with profile snapshots) and evaluations that read, learn and forecast."""
    commands = [
        ["train", "--process", "all", "--trials", "6", "--profiles", "p", "--seed", "2", "--config", str(config)],
        ["evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "5", "--seed", "2"],
        ["evaluate", "--selector", "random", "--runs", "1", "--trials", "6", "--seed", "3"],
        ["evaluate", "--selector", "oracle", "--runs", "1", "--trials", "3", "--seed", "4"],
        ["evaluate", "--selector", "coordinated", "--profiles", "p", "--learn", "--runs", "1", "--trials", "3",
         "--seed", "5"],
    ]
    outputs = []
    for args in commands:
        result = runner.invoke(app, ["--db", str(db), *args, "--workers", str(workers), "--json"])
        assert result.exit_code == 0, result.output
        outputs.append(json.loads(result.output))
    return outputs


@pytest.fixture(scope="module")
def two_stores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list, list]:  # type: ignore[type-arg]
    folder = tmp_path_factory.mktemp("parallel")
    config = folder / "blocks.toml"
    config.write_text("[experiment]\nblock_trials = 3\n", encoding="utf-8")  # snapshots too
    serial, parallel = folder / "serial.db", folder / "parallel.db"
    out1 = run_all(serial, 1, config)
    out2 = run_all(parallel, 2, config)
    return serial, parallel, out1, out2


@pytest.mark.parametrize("table", list(RESULT_QUERIES))
def test_workers_2_store_exactly_what_workers_1_store(two_stores, table: str) -> None:
    serial, parallel, _, _ = two_stores
    a, b = stored(serial)[table], stored(parallel)[table]
    assert a, f"nothing stored in {table}"
    assert a == b


def test_summaries_and_physics_steps_agree(two_stores) -> None:
    _, _, out1, out2 = two_stores
    for s1, s2 in zip(out1, out2):
        assert s1["physics_steps"] == s2["physics_steps"] > 0
        assert [{k: v for k, v in r.items()} for r in s1["runs"]] == [{k: v for k, v in r.items()} for r in s2["runs"]]


def _square(job: int, item: int) -> tuple[int, int]:
    return (item, item * item + job)


def test_pool_returns_results_in_order_in_chunks() -> None:
    items = list(range(203))  # chunks of LARGEST_CHUNK shrinking to 1, a window's worth in flight
    assert chunk_size(len(items), 2, LARGEST_CHUNK, SPLIT) == LARGEST_CHUNK
    assert chunk_size(7, 2, LARGEST_CHUNK, SPLIT) == 1
    chunks = make_chunks(items, 2, LARGEST_CHUNK, SPLIT)
    assert [i for c in chunks for i in c] == items and len(chunks[0]) == LARGEST_CHUNK and len(chunks[-1]) == 1
    bigger = make_chunks(items, 2, largest=64, split=2)  # dask's: fewer tasks, the same order and tail
    assert [i for c in bigger for i in c] == items and len(bigger[0]) == 203 // 4 and len(bigger[-1]) == 1
    assert len(bigger) < len(make_chunks(items, 2, largest=64, split=SPLIT)) < len(chunks)
    with PoolExecutor(2) as pool:
        got = list(pool.map_ordered(_square, 7, items))
        assert got == list(SerialExecutor().map_ordered(_square, 7, items))
        assert list(pool.map_ordered(_square, 1, [])) == []
        assert list(pool.map_ordered(_square, 2, [5])) == [(5, 27)]  # a second job on the same pool


def imports_of(module: str) -> set[str]:
    """The modules a module's source imports, at its top or in a function."""
    import ast
    import importlib.util

    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    found = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    return found | {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}


def test_executors_are_chosen_by_name_and_the_pool_never_imports_dask() -> None:
    """The executor is found through its registered name (executor.EXECUTORS), so the local
    pool's module imports neither dask's module nor dask; one worker is this process."""
    import subprocess
    import sys

    from delibctl.experiments.executor import EXECUTORS, executor_class, make_executor

    assert EXECUTORS.names()[:2] == ("local", "dask")
    assert executor_class("local") is PoolExecutor and not PoolExecutor.takes_scheduler
    assert isinstance(make_executor(1), SerialExecutor)
    with pytest.raises(ValueError, match=r"^--executor: unknown executor 'foo' \(choose from local, dask"):
        make_executor(2, "foo")
    with pytest.raises(ValueError, match="^--scheduler: only with --executor dask$"):
        make_executor(2, "local", "tcp://127.0.0.1:1")
    assert not [m for m in imports_of("delibctl.experiments.executor") if "dask" in m]
    assert "delibctl.experiments.executor" not in imports_of("delibctl.experiments.dask_executor")
    assert not [m for m in imports_of("delibctl.experiments.execution") if m.startswith("delibctl")]
    probe = ("import sys, delibctl.experiments.executor as e; e.make_executor(1);"
             "print(sorted(m for m in sys.modules if 'dask' in m or m == 'distributed'))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def _fails(job: int, item: int) -> int:
    raise ValueError(f"task {item} of job {job} failed")


def test_submit_runs_tasks_and_raises_what_they_raise() -> None:
    """submit: tasks started now, results taken later in any order; a failure reaches the
    caller of result() with its own exception, in a pool as in this process."""
    for executor in (SerialExecutor(), PoolExecutor(2)):
        with executor:
            pending = [executor.submit(_square, 3, i) for i in range(5)]
            assert [p.result() for p in reversed(pending)] == [(i, i * i + 3) for i in reversed(range(5))]
            failed = executor.submit(_fails, 1, 9)
            with pytest.raises(ValueError, match="task 9 of job 1 failed"):
                failed.result()


def test_pool_workers_leave_sigint_and_sigterm_to_the_parent() -> None:
    """A Ctrl-C reaches the whole process group, a SIGTERM may too: the workers ignore both
    (a worker dying on its own could take the pool's locks with it) and go on working; they
    are gone once the pool is closed, mid-map too, and a task it never finished says so."""
    with PoolExecutor(2) as pool:
        assert list(pool.map_ordered(_square, 0, range(8))) == [(i, i * i) for i in range(8)]
        workers = list(pool._pool._pool)
        for worker in workers:
            os.kill(worker.pid, signal.SIGINT)
            os.kill(worker.pid, signal.SIGTERM)
        assert list(pool.map_ordered(_square, 1, range(64))) == [(i, i * i + 1) for i in range(64)]
        assert pool._pool._pool == workers and all(w.exitcode is None for w in workers)
        stream = pool.map_ordered(_square, 2, range(400))
        assert next(stream) == (0, 2)
        late = pool.submit(_square, 3, 5)
    assert all(w.exitcode is not None for w in workers)
    try:
        assert late.result() == (5, 28)
    except PoolClosed:
        pass  # closed before a worker took it: said, not waited for


def test_grouped_commits_store_what_single_commits_store(tmp_path: Path) -> None:
    """Committing finished trials together (the default) or one by one stores the same rows."""
    from delibctl.config import DEFAULT
    from delibctl.experiments.batch import Batch, run_batch
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan
    from delibctl.store import Store

    cfg = DEFAULT.replace("experiment", block_trials=2)
    plans = tuple(RunPlan(kind="train", selector=p, seed=9, stream=TRAIN_STREAM, trials=5) for p in ("binary", "quantitative"))
    dbs = []
    for seconds in (0.0, 3600.0):
        db = tmp_path / f"commit-{seconds:g}.db"
        saved: list[int] = []
        with Store.open(f"sqlite:///{db}", create=True) as store:
            run_batch(store, Batch("b", "train", cfg, plans, "p", True), SerialExecutor(), block_trials=2,
                      commit_seconds=seconds, on_trial=lambda r: saved.append(r.seed))
        assert len(saved) == 10  # every trial reported once it is committed
        dbs.append(db)
    assert stored(dbs[0]) == stored(dbs[1])


def test_a_batch_that_only_reads_profiles_goes_to_the_pool_as_one_stream() -> None:
    """Coordinated runs that read a profile set (and do not learn) are independent trials: on
    a pool every run of the batch goes out in one ordered stream (no drain at each run's end),
    each run reading the set as it stood when the batch began, with the results a serial run
    gets; a coordinator that learns as it goes is left run by run."""
    from delibctl.config import DEFAULT
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan, evaluate_stream, execute, prefetch

    table = ProfileTable()
    for process in ("binary", "quantitative"):
        train = RunPlan(kind="train", selector=process, seed=2, stream=TRAIN_STREAM, trials=2)
        for _ in execute(train, DEFAULT, table, range(2)):
            pass
    assert table.entries(), "training learnt nothing"
    reads = [RunPlan(kind="evaluate", selector="coordinated", seed=2, stream=evaluate_stream(r), trials=2) for r in range(2)]

    serial = [[without_wall_time(r) for _, r in execute(p, DEFAULT, table, range(2))] for p in reads]
    loads: list[int] = []

    def profiles() -> ProfileTable:
        loads.append(1)
        return table

    with PoolExecutor(2) as pool:
        streams = prefetch(DEFAULT, [(p, range(2)) for p in reads], pool, profiles)
        assert streams is not None and len(streams) == 2
        assert [[without_wall_time(r) for r in s] for s in streams] == serial
        assert loads == [1]  # the set is read once, for every run of the batch
        learning = [RunPlan(kind="evaluate", selector="coordinated", seed=2, stream=evaluate_stream(0), trials=2,
                            learn=True)]
        assert prefetch(DEFAULT, [(p, range(2)) for p in learning], pool, profiles) is None
        assert prefetch(DEFAULT, [(p, range(2)) for p in reads], pool, None) is None  # no set to read


def test_closing_gives_up_on_a_result_whose_lock_a_signal_left_held(monkeypatch: pytest.MonkeyPatch) -> None:
    """A signal landing inside Event.wait's ``with`` (the Condition's lock taken, the block not
    yet entered) leaves that result's lock held for ever: the pool's result thread then blocks
    setting it, and a close that waited on the result would never return (a `train` outlived
    SIGTERM so in a stress run). The close polls the results instead and, past its drain time,
    stops the workers as for a lost task. The held lock is made deterministic here."""
    import threading
    import time

    from delibctl.experiments import executor

    monkeypatch.setattr(executor, "DRAIN_S", 0.5)  # (GRACE_S as it is: the kill waits for the pool's thread)
    pool = PoolExecutor(2)
    inner = pool._pool  # multiprocessing's pool: its workers, replacements included, in _pool
    result = pool._send(time.sleep, 0.2)
    held = result._event._cond  # as the interrupted wait left it
    held.acquire()
    try:
        closing = threading.Thread(target=pool.close, daemon=True)
        closing.start()
        closing.join(30)
        assert not closing.is_alive(), "the close waited on the held lock"
        assert not result.ready()  # its result could not be set: given up on, not waited for
        # No worker left, and none to come (a replacement forked for a killed one would ignore
        # SIGTERM, and Python's exit would wait for it for ever).
        inner._worker_handler.join(10)
        assert not inner._worker_handler.is_alive(), "the pool's thread goes on forking workers"
        assert [w.pid for w in inner._pool if w.is_alive()] == []
    finally:
        held.release()
        for worker in inner._pool:  # (so that a failure here does not hang the test run's exit)
            if worker.is_alive():
                worker.kill()
