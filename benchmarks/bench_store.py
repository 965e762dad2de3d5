"""Samples stored per second: Store.save_trials against raw sqlite3 executemany, same schema.

Both write the same trials and samples into fresh databases built by the store's migrations,
with the same SQLite settings (WAL, synchronous=NORMAL) and one transaction per batch, so the
ratio is what the store's layers (SQLAlchemy, dict rows, the duplicate check) cost. A third row
shows training's real call: one trial per call, plus the whole profile table (504 rows) saved
with it.

    PYTHONPATH=. python benchmarks/bench_store.py [--trials 400] [--cycles 60] [--batch 10]
"""

from __future__ import annotations

import argparse
import sqlite3
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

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


def bench_store(folder: Path, trials: Trials, batch: int) -> float:
    _, store, run = new_run(folder, "store.db")
    started = time.perf_counter()
    for k in range(0, len(trials), batch):
        store.save_trials(run, trials[k : k + batch], None, None, None)
    elapsed = time.perf_counter() - started
    store.close()
    return elapsed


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


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--cycles", type=int, default=60)
    ap.add_argument("--batch", type=int, default=10, help="trials per save_trials call / transaction")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many")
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


if __name__ == "__main__":
    main()
