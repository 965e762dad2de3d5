"""delibctl's performance targets, each measured beside its baseline in one run (issue 6).

Every figure is a ratio against a baseline measured in the same process (or, for start-up and
memory, the same kind of fresh process), interleaved, best of the repeats, so a noisy shared
machine moves both sides together. The whole-study rows (study, parallel, dask), minutes a run,
alternate their order between repeats and report geometric means instead: a host that drifts
during the quarter of an hour they take would otherwise favour whichever side ran second.
Prints a table: figure, measured, baseline, ratio, target, met. These are benchmarks, not
tests: nothing fails on speed.

    python benchmarks/run.py            # the full pass (about 15 minutes on 2 cores)
    python benchmarks/run.py --quick    # every figure at a small scale (about 2 minutes)
    python benchmarks/run.py --only trial,store --json out.json
    python benchmarks/run.py --only study --full-study   # the default config's whole reproduce
    python benchmarks/run.py --only study,parallel,dask --full-study --repeats 2   # ABBA, ~40 minutes
    python benchmarks/run.py --only store,scale --postgres postgresql+psycopg://USER@HOST:PORT/DB  # also PostgreSQL

Sections (``--only``): trial, study, parallel, dask, store, scale, memory, startup, policies.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import random
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

SECTIONS = ("trial", "study", "parallel", "dask", "store", "scale", "memory", "startup", "policies")


@dataclass
class Row:
    figure: str
    measured: str
    baseline: str
    ratio: float | None
    target: str
    met: bool | None
    note: str = ""


ROWS: list[Row] = []


def add(figure: str, measured: str, baseline: str, ratio: float | None, target: str, met: bool | None,
        note: str = "") -> None:
    ROWS.append(Row(figure, measured, baseline, ratio, target, met, note))
    mark = {True: "met", False: "NOT MET", None: "-"}[met]
    r = "-" if ratio is None else f"{ratio:.2f}"
    print(f"  -> {figure}: {measured} vs {baseline}: {r} (target {target}) {mark}" + (f"  [{note}]" if note else ""),
          flush=True)


# --------------------------------------------------------------------------- shared helpers


def invoke(args: list[str]) -> tuple[float, Any]:
    """Run a delibctl command in this process; (wall seconds, parsed --json output or text)."""
    from typer.testing import CliRunner

    from delibctl.cli.app import app

    runner = CliRunner()
    started = time.perf_counter()
    result = runner.invoke(app, args)
    wall = time.perf_counter() - started
    if result.exit_code != 0:
        raise SystemExit(f"delibctl {' '.join(args)} failed ({result.exit_code}): {result.output}\n{result.exception!r}")
    try:
        return wall, json.loads(result.output)
    except json.JSONDecodeError:
        return wall, result.output


def fresh_store(folder: Path, name: str) -> Path:
    """An empty database at the schema head (built outside any timing)."""
    from delibctl.store import Store

    path = folder / name
    for extra in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
        extra.unlink(missing_ok=True)
    Store.open(f"sqlite:///{path}", create=True).close()
    return path


def stored_trials(db: Path) -> list[tuple[int, int, int]]:
    """(seed, steps, extra_steps) of every trial in the database."""
    con = sqlite3.connect(db)
    try:
        return [tuple(r) for r in con.execute("SELECT seed, steps, extra_steps FROM trials ORDER BY id")]  # type: ignore[misc]
    finally:
        con.close()


def bare_engine_seconds(trials: Iterable[tuple[int, int, int]], direct: bool = False) -> float:
    """Bare ``space.step`` of each trial's scene for the trial's number of steps (``direct``:
    the engine's own step as the World calls it, engine.engine_step, without pymunk's
    Python wrapper: the stricter baseline).

    The World of the trial's seed (goalie parked at its guard position) stepped ``steps`` times,
    and for oracle/perfect trials the robot-free World stepped ``extra_steps`` times (their
    forecast). Only the stepping is timed, not building the worlds.
    """
    from delibctl import seeding
    from delibctl.config import DEFAULT
    from delibctl.world.engine import engine_step
    from delibctl.world.field import draw_scenario
    from delibctl.world.simulator import World

    w = DEFAULT.world
    dt = w.dt
    total = 0.0
    for seed, steps, extra in trials:
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
        for n, robot in ((steps, True), (extra, False)):
            if n <= 0:
                continue
            space = World(w, scenario, with_robot=robot).space
            step = engine_step(space) if direct else space.step
            step(dt)  # the first step checks the new bodies (pymunk's full step either way)
            started = time.perf_counter()
            for _ in range(n):
                step(dt)
            total += time.perf_counter() - started
    return total


def warm_up() -> None:
    """Import everything and acquire the predictors' knowledge once (start-up, not measured)."""
    from delibctl.config import DEFAULT
    from delibctl.experiments.runs import built_processes

    built_processes(DEFAULT)


# --------------------------------------------------------------------------- 1. trial loop


def bench_trial(folder: Path, trials: int, repeats: int) -> None:
    print(f"[trial] evaluate --selector quantitative, {trials} trials, best of {repeats}", flush=True)
    warm_up()
    best_eval = best_bare = best_direct = float("inf")
    steps = 0
    reported_ok = True
    for rep in range(repeats):
        db = fresh_store(folder, "trial.db")
        wall, out = invoke(["--db", str(db), "evaluate", "--selector", "quantitative", "--runs", "1", "--trials",
                            str(trials), "--seed", "1", "--workers", "1", "--json"])
        rows = stored_trials(db)
        stored = sum(s + e for _, s, e in rows)
        reported_ok &= out["physics_steps"] == stored and len(rows) == trials
        steps = stored
        bare = bare_engine_seconds(rows)
        direct = bare_engine_seconds(rows, direct=True)
        best_eval, best_bare, best_direct = min(best_eval, wall), min(best_bare, bare), min(best_direct, direct)
        print(f"    repeat {rep + 1}: evaluate {wall:.3f} s, bare space.step {bare:.3f} s ({wall / bare:.2f}), "
              f"bare engine step {direct:.3f} s ({wall / direct:.2f})", flush=True)
    ratio = best_eval / best_bare
    add("evaluate (quantitative, stored) / bare space.step", f"{best_eval:.2f} s", f"{best_bare:.2f} s", ratio,
        "<= 1.5", ratio <= 1.5, f"{trials} trials, {steps:,} steps, {best_bare / steps * 1e6:.2f} us/step bare")
    ratio = best_eval / best_direct
    add("evaluate / bare engine step (cpSpaceStep, no wrapper)", f"{best_eval:.2f} s", f"{best_direct:.2f} s", ratio,
        "-", None, f"{best_direct / steps * 1e6:.2f} us/step: what the world itself calls; not the issue's baseline")
    add("evaluate --json physics_steps = stored steps", "yes" if reported_ok else "NO", "-", None, "equal", reported_ok)


# --------------------------------------------------------------------------- 2/3. study and parallel


def study_config(folder: Path, scale: dict[str, int] | None) -> list[str]:
    """reproduce arguments for a scaled study (None: the default config, the whole study)."""
    if scale is None:
        return []
    cfg = folder / "study.toml"
    cfg.write_text(
        "[experiment]\n" + "".join(f"{k} = {v}\n" for k, v in scale.items()), encoding="utf-8"
    )
    return ["--config", str(cfg)]


STUDY_PROBE = r"""
import json, os, resource, sys, time
from typer.testing import CliRunner
from delibctl.cli.app import app
import delibctl.experiments.study, delibctl.store.sqlstore, scipy.stats  # start-up: imports, not timed

def cpu(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime

if "BENCH_START_AT" in os.environ:  # on the shared clock: two runs timed side by side start together
    time.sleep(max(0.0, float(os.environ["BENCH_START_AT"]) - time.monotonic()))
c0 = cpu(resource.RUSAGE_SELF)
t0 = time.monotonic()  # the clock every process shares (bench_occupancy.py's workers log on it)
result = CliRunner().invoke(app, json.loads(sys.argv[1]))
t1 = time.monotonic()
assert result.exit_code == 0, (result.output, repr(result.exception))
print(json.dumps({"wall": t1 - t0, "start": t0, "end": t1, "parent_cpu": cpu(resource.RUSAGE_SELF) - c0,
                  "workers_cpu": cpu(resource.RUSAGE_CHILDREN), "out": json.loads(result.output)}))
"""


# A logged run (bench_occupancy.py's view, bench_dask's host-corrected ratio): the workers append
# every task's start, end, task thread's CPU and, on Linux, its wait for a core (/proc's
# schedstat) to $DELIBCTL_OCCUPANCY_LOG/<pid>, on the monotonic clock the probe times on.
TASK_LOGGING = r"""
import os, threading, time

def waited() -> float:  # seconds this thread has spent runnable but waiting for a core (Linux; else 0)
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return 0.0

def logged(original):
    log = os.environ["DELIBCTL_OCCUPANCY_LOG"]
    def run(*args):
        t0, c0, w0 = time.monotonic(), time.thread_time(), waited()
        try:
            return original(*args)
        finally:
            with open(f"{log}/{os.getpid()}", "a") as f:
                f.write(f"{t0} {time.monotonic()} {time.thread_time() - c0} {waited() - w0}\n")
    # Pickled by name, as the original: a task is sent as a reference to the module's
    # attribute, which (here, and in the workers) is this wrapper.
    run.__module__, run.__qualname__ = original.__module__, original.__qualname__
    return run
"""

# The study probe with the pool's tasks logged (its workers fork after the wrappers are in place).
LOGGED_PROBE = TASK_LOGGING + r"""
import delibctl.experiments.executor as executor

executor._call_chunk = logged(executor._call_chunk)  # looked up when each task is sent
executor._call = logged(executor._call)
""" + STUDY_PROBE

# dask's workers are spawned, not forked: each runs this at its start (distributed.worker.preload).
DASK_PRELOAD = TASK_LOGGING + r"""
import delibctl.experiments.dask_executor as dask_executor

if not hasattr(dask_executor._run_chunk, "logged"):  # dask may run a worker's preload more than once
    dask_executor._run_chunk = logged(dask_executor._run_chunk)
    dask_executor._run_chunk.logged = True
"""


def task_log(log: Path) -> dict[str, list[tuple[float, float, float, float]]]:
    """A logged run's tasks by worker pid: (start, end, thread CPU, wait for a core) each."""
    return {f.name: [tuple(float(x) for x in line.split()) for line in f.read_text().splitlines()]  # type: ignore[misc]
            for f in log.iterdir()}


def machine_busy_seconds() -> float:
    """CPU seconds all processes on the machine have used since boot (/proc/stat), or nan."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return float("nan")
    ticks = [int(x) for x in fields]
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)
    return (sum(ticks[:8]) - idle) / os.sysconf("SC_CLK_TCK")


@dataclass
class StudyRun:
    wall: float  # the command, timed inside its interpreter (start-up excluded)
    steps: int
    parent_cpu: float
    workers_cpu: float
    foreign_cores: float  # other processes' average CPU use during the run
    db: Path
    steps_match: bool  # the reported physics_steps equal the stored trials' steps
    start: float = 0.0  # the timed part, on the shared monotonic clock
    end: float = 0.0
    log: Path | None = None  # a logged run's task log (task_log)
    task_cpu: float = float("nan")  # a logged run's task threads' CPU: the trials' own, on this host


def run_study(folder: Path, args: list[str], workers: int, tag: str, executor: str = "local",
              log_tasks: bool = False) -> StudyRun:
    """reproduce in a fresh interpreter, with its own and its workers' CPU time (a dask
    cluster's workers are the command's grandchildren: their CPU time is counted only if they
    were waited for, so compare dask runs by wall time, or by their logged task threads' CPU)."""
    return run_studies(folder, args, [(workers, tag)], executor, log_tasks)[0]


def run_studies(folder: Path, args: list[str], runs: list[tuple[int, str]], executor: str = "local",
                log_tasks: bool = False) -> list[StudyRun]:
    """Several reproduces at once, one fresh interpreter and store each, ``runs`` (workers, tag).

    Their timed parts start together (a start time on the shared clock, past every
    interpreter's imports): two serial runs side by side measure what two busy cores of this
    host give the very work a pool divides (bench_study). ``log_tasks``: the workers log every
    task (TASK_LOGGING; one line a task, appended after it ends) to ``folder/tasks-<tag>``."""
    dbs = [fresh_store(folder, f"study-{tag}.db") for _, tag in runs]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if len(runs) > 1:
        env["BENCH_START_AT"] = str(time.monotonic() + PAIR_LEAD_S)
    logs: list[Path | None] = [None] * len(runs)
    if log_tasks:
        logs = [folder / f"tasks-{tag}" for _, tag in runs]
        for log in logs:
            shutil.rmtree(log, ignore_errors=True)
            log.mkdir(parents=True)
        if executor == "dask":
            preload = folder / "task_log_preload.py"
            preload.write_text(DASK_PRELOAD, encoding="utf-8")
            env["DASK_DISTRIBUTED__WORKER__PRELOAD"] = json.dumps([str(preload)])
    busy0, t0 = machine_busy_seconds(), time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", LOGGED_PROBE if log else STUDY_PROBE,
             json.dumps(["--db", str(db), "reproduce", *args, "--workers", str(workers), "--executor", executor,
                         "--json"])],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env={**env, "DELIBCTL_OCCUPANCY_LOG": str(log)} if log else env)
        for (workers, _), db, log in zip(runs, dbs, logs)
    ]
    outputs = [proc.communicate() for proc in procs]
    busy1, elapsed = machine_busy_seconds(), time.perf_counter() - t0
    datas = []
    for proc, (out, err) in zip(procs, outputs):
        if proc.returncode != 0:
            raise SystemExit(f"reproduce failed: {err[-2000:]}")
        datas.append(json.loads(out.strip().splitlines()[-1]))
    ours = sum(d["parent_cpu"] + d["workers_cpu"] for d in datas)
    foreign = max(0.0, (busy1 - busy0 - ours) / elapsed) if elapsed > 0 else float("nan")
    results = []
    for data, db, log in zip(datas, dbs, logs):
        stored = sum(s + e for _, s, e in stored_trials(db))
        if data["out"]["physics_steps"] != stored:
            print(f"    WARNING: reproduce reported {data['out']['physics_steps']} physics steps, the store holds {stored}")
        task_cpu = sum(c for tasks in task_log(log).values() for _, _, c, _ in tasks) if log else float("nan")
        results.append(StudyRun(data["wall"], data["out"]["physics_steps"], data["parent_cpu"], data["workers_cpu"],
                                foreign, db, data["out"]["physics_steps"] == stored, data["start"], data["end"],
                                log, task_cpu))
    return results


PAIR_LEAD_S = 6.0  # time for both interpreters' imports (1.5-3 s each on this host, side by side)


def bench_study(folder: Path, scale: dict[str, int] | None, repeats: int, parallel: bool, serial: bool) -> None:
    """The whole study serially, on a pool of two, and as two serial runs side by side.

    The host's speed drifts by tens of percent within a quarter of an hour, so a ratio of two
    runs taken one after the other carries the drift: the order alternates between repeats
    (serial, pool, pair; then pair, pool, serial), each kind then sits at the same mean position,
    and every figure is a geometric mean over the repeats, which cancels a steady drift. With
    one repeat the serial run goes first and the row says so.
    """
    args = study_config(folder, scale)
    label = "the default config (whole study)" if scale is None else ", ".join(f"{k}={v}" for k, v in scale.items())
    print(f"[study] reproduce, {label}; {repeats} repeat{'s' if repeats > 1 else ''}, the order alternating",
          flush=True)
    serials: list[StudyRun] = []
    pools: list[StudyRun] = []
    duos: list[list[StudyRun]] = []
    bares: list[float] = []
    trials = 0
    speedups: list[float] = []  # per repeat: serial wall / pool wall
    for rep in range(repeats):
        order = ["serial", "pool", "pair"]
        if rep % 2:
            order.reverse()
        for kind in order:
            if kind == "serial" and serial:
                r1 = run_study(folder, args, 1, f"w1-{rep}")
                rows = stored_trials(r1.db)
                trials = len(rows)
                bare = bare_engine_seconds(rows)
                serials.append(r1)
                bares.append(bare)
                print(f"    repeat {rep + 1}: reproduce --workers 1 {r1.wall:.2f} s, bare {bare:.2f} s "
                      f"({r1.wall / bare:.2f}), {trials} trials, {r1.steps:,} steps; other processes used "
                      f"{r1.foreign_cores:.2f} cores", flush=True)
            elif kind == "pool" and parallel:
                r2 = run_study(folder, args, 2, f"w2-{rep}")
                pools.append(r2)
                print(f"    repeat {rep + 1}: reproduce --workers 2 {r2.wall:.2f} s (parent {r2.parent_cpu:.1f} s CPU, "
                      f"workers {r2.workers_cpu:.1f} s CPU); other processes used {r2.foreign_cores:.2f} cores",
                      flush=True)
            elif kind == "pair" and parallel and serial:
                # The same serial command twice at once, each in its own process and store: what
                # two busy cores of this host give the very work the pool divides, with no pool.
                duo = run_studies(folder, args, [(1, f"pair-a-{rep}"), (1, f"pair-b-{rep}")])
                duos.append(duo)
                print(f"    repeat {rep + 1}: two reproduce --workers 1 at once {duo[0].wall:.2f} s and "
                      f"{duo[1].wall:.2f} s ({sum(r.parent_cpu for r in duo):.1f} s CPU in all); other processes "
                      f"used {duo[0].foreign_cores:.2f} cores", flush=True)
        if serials and pools and len(serials) == len(pools):
            speedups.append(serials[-1].wall / pools[-1].wall)
    scale_note = "whole study" if scale is None else "scaled: " + label
    how = (f"geometric means of {repeats} repeats in alternating order" if repeats > 1
           else "one repeat, the serial run first (a drifting host biases it)")
    serial_wall = gmean(r.wall for r in serials) if serials else float("nan")
    if serials:
        bare_wall = gmean(bares)
        ratio = serial_wall / bare_wall
        add("reproduce --workers 1 / bare space.step of its steps", f"{serial_wall:.1f} s", f"{bare_wall:.1f} s",
            ratio, "<= 2.5", ratio <= 2.5, f"{scale_note}; {trials} trials, {serials[0].steps:,} steps; {how}")
        add("reproduce --json physics_steps = stored steps",
            "yes" if all(r.steps_match for r in serials + pools) else "NO", "-", None, "equal",
            all(r.steps_match for r in serials + pools))
    prints = {store_fingerprint(r.db) for r in serials + pools}
    if prints:
        same = len(prints) == 1
        both_kinds = bool(serials and pools)
        add("reproduce db fingerprint" + (" (--workers 1 = 2)" if both_kinds else ""),
            next(iter(prints))[:12] + "…" if same else f"{len(prints)} different", "-", None, "unchanged",
            same if both_kinds else None,
            f"{scale_note}; every run of the section; compare with the code before a change "
            "(benchmarks/results_hash.py, `delibctl db fingerprint`)")
    speedup = None
    if serials and pools:
        pool_wall = gmean(r.wall for r in pools)
        speedup = serial_wall / pool_wall
        cpu_growth = gmean(r.parent_cpu + r.workers_cpu for r in pools) / gmean(
            r.parent_cpu + r.workers_cpu for r in serials)
        add("reproduce speed-up, --workers 2 vs 1", f"{pool_wall:.1f} s", f"{serial_wall:.1f} s", speedup, ">= 1.8x",
            speedup >= 1.8,
            f"{scale_note}; {os.cpu_count()} cores; {how}; per repeat {', '.join(f'{p:.2f}' for p in speedups)}; "
            f"other processes busy on {max(r.foreign_cores for r in pools):.2f} of them at most during the "
            f"parallel runs; parent {gmean(r.parent_cpu for r in pools):.1f} s CPU, workers "
            f"{gmean(r.workers_cpu for r in pools):.1f} s CPU, total CPU x{cpu_growth:.2f} of the serial run's")
    if serials and duos:
        both = gmean(max(r.wall for r in duo) for duo in duos)
        rate = 2 * serial_wall / both
        pair_cpu = gmean(sum(r.parent_cpu + r.workers_cpu for r in duo) for duo in duos) / (
            2 * gmean(r.parent_cpu + r.workers_cpu for r in serials))
        overlap = statistics.fmean(
            (min(r.end for r in duo) - max(r.start for r in duo)) / max(r.wall for r in duo) for duo in duos)
        pool = f"; the pool's speed-up is {speedup / rate:.0%} of it" if speedup is not None else ""
        add("two --workers 1 at once: 2 x one alone / their wall", f"{both:.1f} s", f"{serial_wall:.1f} s", rate, "-",
            None, f"{scale_note}; no pool: what this host's two busy cores give the same work; each used "
            f"x{pair_cpu:.2f} of the lone run's CPU; side by side {overlap:.0%} of the time{pool}; {how}")


def gmean(values: Iterable[float]) -> float:
    """The geometric mean: for ratios of runs in alternating order, what cancels a steady drift."""
    return statistics.geometric_mean(list(values))


def store_fingerprint(db: Path) -> str:
    """``delibctl db fingerprint``'s digest of a SQLite store's results."""
    from delibctl.store import Store
    from delibctl.store.fingerprint import fingerprint

    with Store.open(f"sqlite:///{db}", create=False) as store:
        return str(fingerprint(store.stored_results())["sha256"])


def ratio_bound(ratios: list[float]) -> tuple[float, float]:
    """The geometric mean of paired ratios and its one-sided 95% upper confidence bound (the
    upper end of the two-sided 90% t-interval of the log ratios; nan with fewer than two
    pairs): "within 10%" is a claim about the bound."""
    from delibctl.experiments.analysis import mean_interval

    logs = [math.log(r) for r in ratios]
    interval = mean_interval(logs, confidence=0.90)
    upper = math.exp(interval.high) if len(logs) >= 2 else float("nan")  # (one value: a zero-width interval)
    return math.exp(interval.mean), upper


def within(gm: float, upper: float, target: float) -> tuple[bool, str]:
    """met only when the upper bound is within the target; the words for what the pairs say."""
    if upper <= target:
        return True, f"within {target:.2f}, significant (one-sided 95% upper bound {upper:.2f})"
    if math.isnan(upper):
        return False, "one pair: no bound"
    if gm <= target:
        return False, f"below {target:.2f}, not significant (one-sided 95% upper bound {upper:.2f})"
    return False, f"above {target:.2f} (one-sided 95% upper bound {upper:.2f})"


def bench_dask(folder: Path, scale: dict[str, int] | None, repeats: int, workers: int = 2) -> None:
    """reproduce on dask (the command's own LocalCluster, started and stopped inside the timed
    command) against the local pool, the same workers, alternating; the stored results equal.

    Two rows. The walls' ratio, and the same ratio host-corrected: this host's speed moves by
    tens of percent within the minutes a pair takes (the walls' log ratio had a standard
    deviation of 0.17 a pair over ten pairs of the whole study), and a slower host makes the
    same trials take more CPU as well as more wall. So every run logs its task threads' CPU
    (TASK_LOGGING), the trials' own cost at that moment, and the corrected ratio is (wall /
    task CPU, dask) over (wall / task CPU, pool): the share of the workers' cores each executor
    kept on trials. What an executor costs on the cores (the servers' and the parent's CPU,
    gaps, a map's tail, the cluster's start and stop) stays in it; the trials' own CPU, the same
    work in both, leaves. Trials that ran on less CPU under dask's spawned workers than under
    the pool's forked ones (seen, not significant, not explained) count against dask here.
    Each row is met only when its one-sided 95% upper bound is within 1.10 (``within``)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        add("reproduce --executor dask / local pool", "skipped", "-", None, "<= 1.10", None,
            "dask is not installed (pip install 'delibctl[dask]')")
        return
    bench_idle_cluster(workers)
    args = study_config(folder, scale)
    label = "the default config (whole study)" if scale is None else ", ".join(f"{k}={v}" for k, v in scale.items())
    print(f"[dask] reproduce --workers {workers}, local pool vs --executor dask, {label}; {repeats} pairs", flush=True)
    runs: dict[str, list[StudyRun]] = {"local": [], "dask": []}
    prints: set[str] = set()
    for rep in range(repeats):
        # Local first, then dask first (as bench_study): a steady drift cancels in the means.
        for executor in ("local", "dask") if rep % 2 == 0 else ("dask", "local"):
            run = run_study(folder, args, workers, f"{executor}{rep}", executor, log_tasks=True)
            runs[executor].append(run)
            prints.add(store_fingerprint(run.db))
            print(f"    pair {rep + 1}: {executor} {run.wall:.2f} s, task threads {run.task_cpu:.1f} s of CPU "
                  f"({run.task_cpu / (workers * run.wall):.1%} of {workers} cores); other processes used "
                  f"{run.foreign_cores:.2f} cores", flush=True)
    pairs = list(zip(runs["local"], runs["dask"]))
    raw = [d.wall / lo.wall for lo, d in pairs]
    corrected = [(d.wall / d.task_cpu) / (lo.wall / lo.task_cpu) for lo, d in pairs]
    how = (f"geometric means of {repeats} pairs in alternating order" if repeats > 1
           else "one pair, the local run first (a drifting host biases it)")
    where = (f"{'whole study' if scale is None else 'scaled: ' + label}; the command's own LocalCluster (its start "
             f"and stop inside the time); {how}; stored results equal: {'yes' if len(prints) == 1 else 'NO'} "
             f"(db fingerprint {', '.join(sorted(f[:12] + '…' for f in prints))})")
    gm, upper = ratio_bound(raw)
    met, says = within(gm, upper, 1.10)
    add(f"reproduce --executor dask / local pool, {workers} workers: walls",
        f"{gmean(r.wall for r in runs['dask']):.1f} s", f"{gmean(r.wall for r in runs['local']):.1f} s", gm,
        "<= 1.10", met, f"{where}; {says}; per pair " + ", ".join(f"{r:.2f}" for r in raw))
    # The corrected walls: each run's wall at the runs' mean trial CPU.
    cpu = gmean(r.task_cpu for rs in runs.values() for r in rs)
    gm, upper = ratio_bound(corrected)
    met, says = within(gm, upper, 1.10)
    add(f"reproduce --executor dask / local pool, {workers} workers: host-corrected",
        f"{gmean(r.wall * cpu / r.task_cpu for r in runs['dask']):.1f} s",
        f"{gmean(r.wall * cpu / r.task_cpu for r in runs['local']):.1f} s", gm, "<= 1.10", met,
        f"each run's wall over its task threads' CPU (trials' CPU: pool "
        f"{gmean(r.task_cpu for r in runs['local']):.1f} s, dask {gmean(r.task_cpu for r in runs['dask']):.1f} s); "
        f"{says}; per pair " + ", ".join(f"{r:.3f}" for r in corrected))


IDLE_S = 10.0  # how long the idle cluster is watched
DASK_DEFAULTS: dict[str, object] = {"distributed.worker.profile.enabled": True}  # dask's own settings throughout


def bench_idle_cluster(workers: int) -> None:
    """The CPU our own LocalCluster burns with nothing to do (its servers' periodic callbacks),
    with its settings and with dask's defaults: on a machine whose cores all run trials, that is
    taken from them whatever the work."""
    import psutil  # type: ignore[import-untyped]  # dask's dependency

    from delibctl.experiments.dask_executor import DaskExecutor

    def idle_cores(executor_class: type[DaskExecutor]) -> float:
        with executor_class(workers):
            time.sleep(2.0)  # started, and past the workers' own start-up
            me = psutil.Process()

            def cpu() -> float:
                total = 0.0
                for proc in [me, *me.children(recursive=True)]:
                    with contextlib.suppress(psutil.Error):
                        times = proc.cpu_times()
                        total += times.user + times.system
                return total

            c0, t0 = cpu(), time.monotonic()
            time.sleep(IDLE_S)
            return (cpu() - c0) / (time.monotonic() - t0)

    class DaskDefaults(DaskExecutor):
        local_config = DASK_DEFAULTS

    print(f"[dask] an idle LocalCluster of {workers} workers, {IDLE_S:g} s, ours vs dask's defaults", flush=True)
    ours, defaults = idle_cores(DaskExecutor), idle_cores(DaskDefaults)
    add(f"idle LocalCluster of {workers} workers: cores of CPU, ours / dask's defaults", f"{ours:.3f}",
        f"{defaults:.3f}", ours / defaults if defaults > 0 else None, "-", None,
        f"scheduler, nannies, client and workers with no task, {IDLE_S:g} s; what it takes from trials on "
        f"{os.cpu_count()} cores: {ours / (os.cpu_count() or 1):.1%} against {defaults / (os.cpu_count() or 1):.1%}")


# --------------------------------------------------------------------------- 4. store


def bench_store_rate(folder: Path, trials: int, repeats: int) -> None:
    import bench_store as bs

    print(f"[store] samples per second: Store.save_trials vs raw sqlite3.executemany, {trials} trials, best of {repeats}",
          flush=True)
    rows = bs.make_trials(trials, 60)
    n = sum(len(r.samples) for _, r in rows)
    best = {"raw": float("inf"), "store": float("inf")}
    for _ in range(repeats):
        for key, fn in (("raw", bs.bench_raw), ("store", bs.bench_store)):
            with tempfile.TemporaryDirectory(dir=folder) as d:
                best[key] = min(best[key], fn(Path(d), rows, 10))
    share = best["raw"] / best["store"]
    add("Store.save_trials samples/s / raw executemany", f"{n / best['store']:,.0f}/s", f"{n / best['raw']:,.0f}/s",
        share, ">= 0.70", share >= 0.7, f"{n:,} samples, 10 trials per transaction")


def bench_store_rate_postgres(server: str | None, trials: int, repeats: int) -> None:
    """The same rows on PostgreSQL: Store.save_trials against raw psycopg executemany and COPY."""
    import bench_store as bs

    figures = ("PG: Store.save_trials samples/s / raw executemany", "PG: Store.save_trials samples/s / raw COPY")
    if server is None:
        for figure in figures:
            add(figure, "-", "-", None, ">= 0.70", None, bs.NO_POSTGRES)
        return
    print(f"[store] PostgreSQL samples per second: Store.save_trials vs raw psycopg executemany and COPY, {trials} "
          f"trials, best of {repeats}", flush=True)
    rows = bs.make_trials(trials, 60)
    n = sum(len(r.samples) for _, r in rows)
    best = bs.best_of_pg(server, rows, 10, repeats)
    store = best["Store.save_trials (PG)"]
    settings = bs.pg_settings(server)
    for figure, raw in zip(figures, ("raw psycopg executemany", "raw psycopg COPY (binary)")):
        share = best[raw] / store
        add(figure, f"{n / store:,.0f}/s", f"{n / best[raw]:,.0f}/s", share, ">= 0.70", share >= 0.7,
            f"{n:,} samples, 10 trials per transaction; {settings}")


def bench_persistence(folder: Path, trials: int, repeats: int) -> None:
    from delibctl.config import DEFAULT
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.experiments.batch import Batch, run_batch
    from delibctl.experiments.executor import SerialExecutor
    from delibctl.experiments.runs import RunPlan, evaluate_stream, execute
    from delibctl.store import Store

    print(f"[store] persistence: run_batch into SQLite vs the same trials without a store, {trials} trials, "
          f"best of {repeats}", flush=True)
    warm_up()
    plan = RunPlan(kind="evaluate", selector="quantitative", seed=1, stream=evaluate_stream(0), trials=trials)
    best = {"with": float("inf"), "without": float("inf")}
    for rep in range(repeats):
        db = fresh_store(folder, "persist.db")
        store = Store.open(f"sqlite:///{db}", create=False)
        started = time.perf_counter()
        run_batch(store, Batch(f"persist-{rep}", "evaluate", DEFAULT, (plan,), None, False), SerialExecutor())
        best["with"] = min(best["with"], time.perf_counter() - started)
        store.close()
        started = time.perf_counter()
        for _ in execute(plan, DEFAULT, ProfileTable(), range(trials), SerialExecutor()):
            pass
        best["without"] = min(best["without"], time.perf_counter() - started)
    extra = best["with"] / best["without"] - 1.0
    add("persistence cost of evaluate (with store / without - 1)", f"{best['with']:.2f} s", f"{best['without']:.2f} s",
        extra, "<= 0.10", extra <= 0.10, f"{trials} trials, one worker")


# --------------------------------------------------------------------------- 4b. online policies


class _Timed:
    """Time spent in a selector's own ``choose`` and ``observe`` (the choosing and the learning,
    not the deliberation they lead to), patched onto its class for the ``with`` block."""

    def __init__(self, cls: type) -> None:
        self.cls, self.seconds, self._saved = cls, 0.0, {}

    def __enter__(self) -> _Timed:
        for name in ("choose", "observe"):
            original = getattr(self.cls, name)
            self._saved[name] = self.cls.__dict__.get(name)

            def timed(obj: Any, *args: Any, _original: Any = original) -> Any:
                started = time.perf_counter()
                try:
                    return _original(obj, *args)
                finally:
                    self.seconds += time.perf_counter() - started

            setattr(self.cls, name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        for name, saved in self._saved.items():
            if saved is None:
                delattr(self.cls, name)
            else:
                setattr(self.cls, name, saved)


def bench_policies(folder: Path, trials: int, repeats: int) -> None:
    """An online policy's evaluate against the greedy coordinator's on the same scenes and profiles:
    what choosing and learning from feedback (the utility, the propensities) add to a run, timed
    inside the selector; and the whole evaluate's wall time, which also moves with what the
    policy chooses (a costlier predictor reasons longer, a trial it ends sooner steps less)."""
    from delibctl.registry import selector_class

    print(f"[policies] evaluate --selector POLICY vs coordinated, {trials} trials, best of {repeats}", flush=True)
    warm_up()
    db = fresh_store(folder, "policies.db")
    invoke(["--db", str(db), "train", "--trials", "30", "--profiles", "p", "--workers", "1", "--json"])
    policies = ("epsilon-greedy", "ucb1", "discounted-ucb", "sliding-ucb", "softmax", "thompson")
    best = {name: float("inf") for name in ("coordinated", *policies)}
    own = dict.fromkeys(best, float("inf"))
    steps: dict[str, int] = {}
    for rep in range(repeats):
        for name in best:  # interleaved: a noisy host moves every side together
            with _Timed(selector_class(name)) as timer:
                wall, out = invoke(["--db", str(db), "evaluate", "--selector", name, "--profiles", "p", "--runs", "1",
                                    "--trials", str(trials), "--name", f"{name}-{rep}", "--workers", "1", "--json"])
            if wall < best[name]:
                best[name], own[name], steps[name] = wall, timer.seconds, out["physics_steps"]
    base = best["coordinated"]
    for name in policies:
        added = (own[name] - own["coordinated"]) / base
        add(f"evaluate {name}: its choosing and learning / coordinated's evaluate", f"{own[name]:.3f} s",
            f"{base:.2f} s", added, "<= 0.10", added <= 0.10,
            f"{trials} trials, the same scenes and profiles, one worker; the coordinator's own choosing "
            f"{own['coordinated']:.3f} s subtracted")
        extra = best[name] / base - 1.0
        add(f"evaluate {name} / coordinated - 1 (whole wall)", f"{best[name]:.2f} s", f"{base:.2f} s", extra, "-",
            None, f"also what it chose: {steps[name]:,} physics steps against {steps['coordinated']:,}")


# --------------------------------------------------------------------------- 5. scale


class _Filler:
    """The synthetic fill's raw connection: sqlite3 executemany, or psycopg COPY on PostgreSQL
    (the store's own inserts would take hours at 10^7 samples; the rows are the same)."""

    def __init__(self, url: str) -> None:
        from sqlalchemy.engine import make_url

        u = make_url(url)
        self.postgres = u.get_backend_name() == "postgresql"
        if self.postgres:
            import psycopg

            self.con: Any = psycopg.connect(u.set(drivername="postgresql").render_as_string(hide_password=False),
                                            autocommit=True)
        else:
            self.con = sqlite3.connect(u.database, isolation_level=None)  # autocommit; fill() runs one transaction
            self.con.execute("PRAGMA journal_mode = WAL")
            self.con.execute("PRAGMA synchronous = OFF")

    def query(self, sql: str, params: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        if self.postgres:
            sql = sql.replace("?", "%s")
        return [tuple(r) for r in self.con.execute(sql, params).fetchall()]

    def insert(self, table: str, columns: tuple[str, ...], rows: list[tuple[Any, ...]]) -> None:
        if self.postgres:
            with self.con.cursor() as cur, cur.copy(f"COPY {table} ({', '.join(columns)}) FROM STDIN") as copy:
                for row in rows:
                    copy.write_row(row)
        else:
            self.con.executemany(f"INSERT INTO {table} ({', '.join(columns)}) VALUES "
                                 f"({', '.join('?' for _ in columns)})", rows)

    def begin(self) -> None:
        self.con.execute("BEGIN")

    def commit(self) -> None:
        self.con.execute("COMMIT")

    def size_bytes(self) -> int:
        if self.postgres:
            return int(self.query("SELECT pg_database_size(current_database())")[0][0])
        return int(self.query("PRAGMA page_count")[0][0]) * int(self.query("PRAGMA page_size")[0][0])

    def close(self) -> None:
        if self.postgres:
            # What autovacuum does to a store grown over time: statistics, and the visibility
            # map that lets PostgreSQL answer from an index alone.
            self.con.execute("VACUUM ANALYZE")
        else:
            self.con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        self.con.close()


def _postgres_database(server: str, name: str, template: str | None = None) -> str:
    """A new database ``name`` on the server (dropped first if there), as a URL; a copy of
    ``template`` if given."""
    from sqlalchemy import create_engine
    from sqlalchemy.engine import make_url

    admin = create_engine(server, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        if template:  # a copy needs the template idle: the in-process command's pool may still hold it
            conn.exec_driver_sql("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                                 f"WHERE datname = '{template}' AND pid <> pg_backend_pid()")
        conn.exec_driver_sql(f'CREATE DATABASE "{name}"' + (f' TEMPLATE "{template}"' if template else ""))
    admin.dispose()
    return make_url(server).set(database=name).render_as_string(hide_password=False)


def build_scale_db(folder: Path, samples: int, postgres: str | None = None) -> tuple[str, str, str]:
    """A store with a real (quick) study and ``samples`` samples in all, the rest synthetic:
    (its --db, the same study's store before it grew, the study's name). On SQLite files in
    ``folder``; with ``postgres`` (a server URL) databases delibctl_scale_small/_big there.

    The reported study's evaluation batches are filled out to the paper's size (20 runs x 100
    trials per selector); the remaining samples belong to another, synthetic study of 140 runs,
    so the commands must find their rows among many others. The fill draws the same rows on
    either database.
    """
    from delibctl.config import DEFAULT
    from delibctl.store import Store

    study = "bench"
    if postgres is None:
        small = str(fresh_store(folder, "small.db"))
    else:
        small = _postgres_database(postgres, "delibctl_scale_small")
    invoke(["--db", small, "reproduce", "--quick", "--name", study, "--workers", "1", "--json"])
    if postgres is None:
        con = sqlite3.connect(small)
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        con.close()
        db = str(folder / "scale.db")
        shutil.copy(small, db)  # the same study before the store grows: the baseline
    else:
        db = _postgres_database(postgres, "delibctl_scale_big", template="delibctl_scale_small")
    arms = [("binary", 10.0), ("qualitative", 20.0), ("qualitative", 30.0), ("qualitative", 40.0),
            ("quantitative", 40.0), ("quantitative", 70.0), ("quantitative", 100.0)]
    outcomes = ("intercepted", "goal", "stopped")
    rnd = random.Random(6)
    store = Store.open(db if postgres else f"sqlite:///{db}", create=False)
    con = _Filler(db if postgres else f"sqlite:///{db}")
    have = con.query("SELECT count(*) FROM samples")[0][0]
    cycles = 20

    def fill(run_id: int, first: int, count: int) -> int:
        nonlocal have
        con.begin()
        con.insert("trials", ("run_id", "trial_index", "seed", "outcome", "duration_s", "steps", "extra_steps",
                              "modelled_ms", "cycles"),
                   [(run_id, first + i, rnd.getrandbits(62), rnd.choice(outcomes), 4.0, 4000, 0, 1200.0, cycles)
                    for i in range(count)])
        ids = [r[0] for r in con.query("SELECT id FROM trials WHERE run_id = ? AND trial_index >= ? "
                                       "ORDER BY trial_index", (run_id, first))]
        rows = []
        for tid in ids:
            for k in range(cycles):
                d, t = arms[rnd.randrange(7)]
                e = rnd.random() * 0.5
                rows.append((tid, k, rnd.randrange(72), d, t, e, -e, t, 0.05, False, True))
        con.insert("samples", ("trial_id", "cycle", "problem_class", "process", "budget_ms", "error", "reward",
                               "modelled_ms", "wall_ms", "exploration", "acted"), rows)
        con.commit()
        have += len(rows)
        return len(rows)

    # 1. the reported study's evaluation batches at the paper's size
    runs = con.query("SELECT r.id, r.name, s.name, r.selector FROM runs r JOIN studies s ON s.id = r.study_id "
                     "WHERE s.name LIKE ? ORDER BY r.id", (f"{study}:exp2:%",))
    by_batch: dict[str, list[tuple[int, str, str]]] = {}
    for rid, name, batch, selector in runs:
        by_batch.setdefault(batch, []).append((rid, name, selector))
    for batch, members in by_batch.items():
        selector = members[0][2]
        for r in range(20):
            if r < len(members):
                rid = members[r][0]
                done = con.query("SELECT count(*) FROM trials WHERE run_id = ?", (rid,))[0][0]
            else:
                rid = store.create_run(name=f"{batch}/{r + 1:02d}-{selector}", kind="evaluate", selector=selector,
                                       process=None, profile_set=None, learn=False, config=DEFAULT.to_dict(), seed=1,
                                       run_index=r + 1, trials_planned=100, study=batch)
                done = 0
            fill(rid, done, 100 - done)
    # 2. another study holding the rest
    other = "synthetic-other"
    store.create_study(name=other, config={"synthetic": True}, seed=0)
    per_run = max(1, (samples - have) // (140 * cycles) + 1)
    k = 0
    while have < samples:
        rid = store.create_run(name=f"{other}/{k + 1:03d}", kind="evaluate", selector=arms[k % 7][0], process=None,
                               profile_set=None, learn=False, config={"synthetic": True}, seed=0, run_index=k,
                               trials_planned=per_run, study=other)
        fill(rid, 0, min(per_run, (samples - have) // cycles + 1))
        k += 1
    con.close()
    store.close()
    return db, small, study


TIMED_CMD = r"""
import json, sys, time
t0 = time.perf_counter()
import delibctl.cli.app
from typer.testing import CliRunner
for name in json.loads(sys.argv[2]):
    try:
        __import__(name)
    except Exception:  # a module only its parent may import; it loads with the command instead
        pass
t1 = time.perf_counter()
result = CliRunner().invoke(delibctl.cli.app.app, json.loads(sys.argv[1]))
t2 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "work": t2 - t1, "exit": result.exit_code, "out": result.output[-300:]}))
"""

LOADED_BY_CMD = r"""
import json, sys
import delibctl.cli.app
from typer.testing import CliRunner
before = set(sys.modules)
result = CliRunner().invoke(delibctl.cli.app.app, json.loads(sys.argv[1]))
print(json.dumps([m for m in sys.modules if m not in before]))
"""


def _python(code: str, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, cwd=ROOT,
                          check=False)
    if proc.returncode != 0:
        raise SystemExit(f"timed command failed: {proc.stderr}")
    return proc.stdout.strip().splitlines()[-1]


def modules_loaded_by(args: list[str]) -> list[str]:
    """Every module the command imports, in load order (its start-up, however lazily it loads)."""
    loaded: list[str] = json.loads(_python(LOADED_BY_CMD, json.dumps(args)))
    return loaded


def timed_command(args: list[str], imports: list[str]) -> dict[str, Any]:
    """The command in a fresh interpreter: its imports (start-up) and then its work, timed apart."""
    data: dict[str, Any] = json.loads(_python(TIMED_CMD, json.dumps(args), json.dumps(imports)))
    if data["exit"] != 0:
        raise SystemExit(f"delibctl {' '.join(args)} failed: {data['out']}")
    return data


SPIN = "while True: pass"


@contextlib.contextmanager
def competing_load(n: int) -> Iterator[None]:
    """``n`` CPU-bound processes beside the timed commands, at their priority: a busy host made
    on purpose, the same every run, instead of waiting for the host's neighbours to be busy."""
    spinners = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(n)]
    try:
        time.sleep(0.2 if n else 0.0)  # started and spinning before the first timed command
        yield
    finally:
        for p in spinners:
            p.kill()
            p.wait()


def bench_scale(folder: Path, samples: int, repeats: int, postgres: str | None, load: int = 0) -> None:
    # These targets are absolute seconds on a shared host whose speed drifts: say how fast it
    # was, as bare space.step of a stored study's scenes (1.0 us per step when quiet).
    host_us: float | None = None
    busy = f"; beside {load} CPU-bound processes (--load)" if load else ""
    for backend in ("sqlite", "postgres"):
        if backend == "postgres" and postgres is None:
            add("scale on PostgreSQL", "skipped", "-", None, "< 1 s", None,
                "skipped: no PostgreSQL (set DELIBCTL_TEST_POSTGRES or --postgres)")
            continue
        print(f"[scale] building a {backend} store with {samples:,} samples", flush=True)
        started = time.perf_counter()
        db, small, study = build_scale_db(folder, samples, postgres if backend == "postgres" else None)
        built = time.perf_counter() - started
        url = db if backend == "postgres" else f"sqlite:///{db}"
        con = _Filler(url)
        counts = {t: con.query(f"SELECT count(*) FROM {t}")[0][0] for t in ("samples", "trials", "runs")}
        size = con.size_bytes()
        con.con.close()
        con = _Filler(small if backend == "postgres" else f"sqlite:///{small}")
        small_samples = con.query("SELECT count(*) FROM samples")[0][0]
        con.con.close()
        print(f"    built in {built:.1f} s: {counts}, {size / 2**30:.2f} GiB", flush=True)
        if host_us is None:
            sample = stored_trials(Path(small))
            host_us = 1e6 * bare_engine_seconds(sample) / max(1, sum(st + ex for _, st, ex in sample))
            print(f"    host speed: {host_us:.2f} us per bare step", flush=True)
        out = folder / "report"
        commands = [
            ("profiles show", ["profiles", "show", study]),
            ("runs list", ["runs", "list"]),
            ("studies list", ["studies", "list"]),
            ("report", ["report", "--study", study, "-o", str(out)]),
        ]
        for label, args in commands:
            # Start-up is every import the command makes, found by running it once on the small store.
            mods = modules_loaded_by(["--db", small, *args])
            best: dict[str, dict[str, float]] = {}
            with competing_load(load):
                for which, path in (("big", db), ("small", small)):
                    best[which] = {"work": float("inf"), "imports": float("inf")}
                    for _ in range(repeats):
                        data = timed_command(["--db", path, *args], mods)
                        best[which] = {k: min(best[which][k], data[k]) for k in best[which]}
            big, base = best["big"]["work"], best["small"]["work"]
            add(f"{label} at {counts['samples']:,} samples ({backend}): work beyond start-up", f"{big:.2f} s",
                f"{base:.2f} s", big / base, "< 1 s", big < 1.0,
                f"baseline: the same command on the store before it grew ({small_samples:,} samples); start-up "
                f"(imports) {best['big']['imports']:.2f} s not counted; {counts['runs']} runs, "
                f"{counts['trials']:,} trials, {size / 2**30:.2f} GiB, built in {built:.0f} s; "
                f"host speed: {host_us:.2f} us per bare step{busy}")


# --------------------------------------------------------------------------- 6. memory


MEMORY_PROBE = r"""
import json, resource, sys, tempfile, time
from typer.testing import CliRunner
from delibctl.cli.app import app
trials = int(sys.argv[1])
with tempfile.TemporaryDirectory() as d:
    t = time.perf_counter()
    r = CliRunner().invoke(app, ["--db", d + "/m.db", "evaluate", "--selector", "quantitative", "--runs", "1",
                                 "--trials", str(trials), "--workers", "1", "--json"])
    assert r.exit_code == 0, r.output
    print(json.dumps({"maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      "seconds": time.perf_counter() - t}))
"""


def bench_memory(small: int, large: int) -> None:
    print(f"[memory] peak RSS of evaluate, {small:,} vs {large:,} trials (fresh interpreters, one worker)", flush=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    peak = {}
    for n in (small, large):
        proc = subprocess.run([sys.executable, "-c", MEMORY_PROBE, str(n)], capture_output=True, text=True, env=env,
                              cwd=ROOT, check=False)
        if proc.returncode != 0:
            raise SystemExit(f"memory probe failed: {proc.stderr}")
        data = json.loads(proc.stdout.strip().splitlines()[-1])
        peak[n] = data["maxrss_kb"] / 1024
        print(f"    {n:,} trials: peak {peak[n]:.1f} MB in {data['seconds']:.1f} s", flush=True)
    growth = peak[large] / peak[small]
    add(f"evaluate peak memory, {large:,} / {small:,} trials", f"{peak[large]:.1f} MB", f"{peak[small]:.1f} MB", growth,
        "<= 1.10", growth <= 1.10)


# --------------------------------------------------------------------------- 7. start-up


def bench_startup(repeats: int) -> None:
    print(f"[startup] delibctl --help vs python -c 'import typer', median of {repeats}, interleaved, "
          "both from compiled bytecode", flush=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("TYPER_USE_RICH", None)
    # Both sides with compiled bytecode, as an installed package has it: typer's .pyc files were
    # written when it was installed, but delibctl here is imported from the source tree, and a
    # host with PYTHONDONTWRITEBYTECODE set (some sandboxes and containers) never writes its
    # .pyc, so every run compiled its ~35 CLI modules (~40 ms, a fifth of the ratio). The cache
    # is a folder of the run's own (PYTHONPYCACHEPREFIX), filled by one untimed run of each.
    pycache = tempfile.mkdtemp(prefix="delibctl-startup-pyc-")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = pycache
    cmds = {
        "help": [sys.executable, "-m", "delibctl", "--help"],
        "typer": [sys.executable, "-c", "import typer"],
    }
    try:
        for cmd in cmds.values():
            subprocess.run(cmd, stdout=subprocess.DEVNULL, env=env, cwd=ROOT, check=True)
        times: dict[str, list[float]] = {k: [] for k in cmds}
        for _ in range(repeats):
            for key, cmd in cmds.items():
                started = time.perf_counter()
                subprocess.run(cmd, stdout=subprocess.DEVNULL, env=env, cwd=ROOT, check=True)
                times[key].append(time.perf_counter() - started)
        loaded = loaded_modules(["-m", "delibctl", "--help"], env)
    finally:
        shutil.rmtree(pycache, ignore_errors=True)
    help_t, typer_t = statistics.median(times["help"]), statistics.median(times["typer"])
    ratio = help_t / typer_t
    add("delibctl --help / python -c 'import typer'", f"{help_t * 1000:.0f} ms", f"{typer_t * 1000:.0f} ms", ratio,
        "<= 2.0", ratio <= 2.0)
    heavy = [m for m in ("numpy", "pymunk", "sqlalchemy", "alembic", "matplotlib", "scipy") if m in loaded]
    add("heavy modules loaded by --help", ", ".join(heavy) or "none", "-", None, "none", not heavy)


def loaded_modules(args: list[str], env: dict[str, str]) -> set[str]:
    proc = subprocess.run([sys.executable, "-X", "importtime", *args], capture_output=True, text=True, env=env,
                          cwd=ROOT, check=True)
    return {line.split("|")[-1].strip().split(".")[0] for line in proc.stderr.splitlines() if "|" in line}


# --------------------------------------------------------------------------- main


def machine() -> str:
    import numpy
    import pymunk
    import sqlalchemy

    return (f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}, pymunk {pymunk.version}, "
            f"numpy {numpy.__version__}, SQLAlchemy {sqlalchemy.__version__}, SQLite {sqlite3.sqlite_version}")


def host_speed() -> float:
    """Microseconds per bare ``space.step`` of the paper's field now (a fixed set of scenes, about
    a second): how fast this shared host was when the table was measured, before and after."""
    from delibctl import seeding

    trials = [(seeding.trial_seed(1, 0, k), 4000, 0) for k in range(50)]
    return 1e6 * min(bare_engine_seconds(trials) for _ in range(3)) / sum(s for _, s, _ in trials)


HOST: list[float] = []  # host_speed() at the start and the end of the run


def print_table() -> None:
    print()
    if HOST:
        print("host: bare space.step " + " -> ".join(f"{u:.2f}" for u in HOST) + " us per step (start -> end)")
    print(f"{'figure':<58} {'measured':>14} {'baseline':>18} {'ratio':>7} {'target':>9}  met")
    for r in ROWS:
        ratio = "-" if r.ratio is None else f"{r.ratio:.2f}"
        met = {True: "yes", False: "NO", None: "-"}[r.met]
        print(f"{r.figure:<58} {r.measured:>14} {r.baseline:>18} {ratio:>7} {r.target:>9}  {met}")
        if r.note:
            print(f"{'':<4}{r.note}")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small scale: every figure in about two minutes")
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections ({', '.join(SECTIONS)})")
    ap.add_argument("--full-study", action="store_true", help="study/parallel: the default config's whole reproduce")
    ap.add_argument("--repeats", type=int, default=None, help="override the repeats of every section")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")
    ap.add_argument("--samples", type=int, default=None,
                    help="scale: samples in the grown store (default 10^7; 10^5 with --quick)")
    ap.add_argument("--load", type=int, default=0, metavar="N",
                    help="scale: time the commands beside N CPU-bound processes (a busy host on purpose; 2 on 2 cores)")
    ap.add_argument("--postgres", default=None, metavar="URL",
                    help="store, scale: also on this PostgreSQL server (a SQLAlchemy URL of a database the user "
                         "may run CREATE DATABASE from; default $DELIBCTL_TEST_POSTGRES)")
    args = ap.parse_args()
    wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = set(wanted) - set(SECTIONS)
    if unknown:
        ap.error(f"unknown sections: {', '.join(sorted(unknown))}")
    q = args.quick
    import bench_store

    postgres = bench_store.postgres_server(args.postgres)

    def reps(full: int, quick: int) -> int:
        return args.repeats if args.repeats is not None else (quick if q else full)

    print(f"machine: {machine()}")
    print(f"scale: {'quick' if q else 'full'}\n", flush=True)
    folder = Path(tempfile.mkdtemp(prefix="delibctl-bench-"))
    study_scale = None if args.full_study else (
        {"train_trials": 12, "block_trials": 6, "validation_trials": 4, "runs": 2, "trials": 8} if q else
        {"train_trials": 60, "block_trials": 30, "validation_trials": 10, "runs": 4, "trials": 40})
    # The whole study takes minutes a run: one repeat unless asked (--repeats 2 alternates the order).
    whole_study_reps = reps(2, 1) if not args.full_study else (args.repeats or 1)
    started = time.perf_counter()
    HOST.append(host_speed())
    try:
        sections: dict[str, Callable[[], None]] = {
            "trial": lambda: bench_trial(folder, 60 if q else 300, reps(3, 2)),
            "study": lambda: bench_study(folder, study_scale, whole_study_reps,
                                         parallel="parallel" in wanted, serial=True),
            "parallel": lambda: None if "study" in wanted else bench_study(
                folder, study_scale, whole_study_reps, parallel=True, serial=True),
            "dask": lambda: bench_dask(folder, study_scale, whole_study_reps),
            "store": lambda: (bench_store_rate(folder, 100 if q else 400, reps(3, 2)),
                              bench_store_rate_postgres(postgres, 100 if q else 400, reps(3, 2)),
                              bench_persistence(folder, 60 if q else 300, reps(3, 2))),
            "scale": lambda: bench_scale(folder, args.samples or (100_000 if q else 10_000_000), reps(3, 1),
                                         postgres, args.load),
            "memory": lambda: bench_memory(100 if q else 1000, 1000 if q else 10_000),
            "startup": lambda: bench_startup(reps(15, 7)),
            "policies": lambda: bench_policies(folder, 40 if q else 200, reps(3, 2)),
        }
        for name in SECTIONS:
            if name in wanted:
                sections[name]()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    HOST.append(host_speed())
    print_table()
    print(f"\n{machine()}; {time.perf_counter() - started:.0f} s in all")
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": machine(), "quick": q, "host_us_per_step": HOST,
                                         "rows": [r.__dict__ for r in ROWS]}, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
