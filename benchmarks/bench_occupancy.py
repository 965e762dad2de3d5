"""Where a parallel ``reproduce`` loses time: how many of the pool's workers are busy, moment by moment.

Runs ``delibctl reproduce --workers N`` (the local pool, or ``--executor dask``: our own
LocalCluster) in a fresh interpreter whose workers log every task they run (start, end, the task
thread's CPU time, and, on Linux, the time it waited for a core: /proc's schedstat), then prints:

* the command's wall time (start-up imports excluded, as in ``run.py``'s study section), the
  parent's CPU and the workers' CPU (user + sys);
* for k = 0..N, the seconds during which exactly k workers were running a task;
* the stretches, between the first task and the last, during which no worker ran a task (the
  pool drained at a run's or a batch's end);
* the gaps a worker spent between two of its tasks (sending a result, taking the next task, and
  waiting for a core while the parent ran), their number, mean and total;
* the workers' task time against their task threads' CPU time and their wait for a core: what
  they lost to other processes (and, on dask, to the worker's own event loop) while running a
  trial.

On a machine with as many cores as workers this tells a pool that waits for work (long gaps at
a map's end, or a parent too slow to send tasks) from one that is simply out of CPU (gaps
at every task, all short, adding up to about half the parent's CPU). Linux (the pool forks
its workers, which inherit the logging; dask's spawned workers get it from a worker preload);
the stored results are those of an ordinary run.

    python benchmarks/bench_occupancy.py [--workers 2] [--executor dask] [-- REPRODUCE_ARGS]
    (default: the local pool, the whole default study)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from run import ROOT, STUDY_PROBE  # (this script's folder is on sys.path when it is run)

# The workers' side: every task's start, end, thread CPU and wait for a core, to LOG/<pid>.
LOGGING = r"""
import os, threading, time

def waited() -> float:  # seconds this thread has spent runnable but waiting for a core (Linux; else 0)
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return 0.0

def logged(original, log):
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

# run.py's study probe (imports untimed, the command's wall and CPU), the pool's tasks logged.
PROBE = LOGGING + r"""
import sys
import delibctl.experiments.executor as executor

executor._call_chunk = logged(executor._call_chunk, sys.argv[2])  # looked up when each task is sent
executor._call = logged(executor._call, sys.argv[2])
""" + STUDY_PROBE

# dask's workers are spawned, not forked: each runs this at its start (distributed.worker.preload).
DASK_PRELOAD = LOGGING + r"""
import delibctl.experiments.dask_executor as dask_executor

if not hasattr(dask_executor._run_chunk, "logged"):  # dask may run a worker's preload more than once
    dask_executor._run_chunk = logged(dask_executor._run_chunk, os.environ["DELIBCTL_OCCUPANCY_LOG"])
    dask_executor._run_chunk.logged = True
"""


def occupancy(tasks: dict[str, list[tuple[float, float]]], start: float, end: float, workers: int) -> list[float]:
    """Seconds of [start, end] during which exactly k workers ran a task, k = 0..workers."""
    events = sorted([(a, 1) for spans in tasks.values() for a, _ in spans]
                    + [(b, -1) for spans in tasks.values() for _, b in spans])
    seconds = [0.0] * (workers + 1)
    busy, before = 0, start
    for t, step in events:
        seconds[min(busy, workers)] += max(0.0, t - before)
        busy, before = busy + step, t
    seconds[0] += max(0.0, end - before)
    return seconds


def idle_stretches(tasks: dict[str, list[tuple[float, float]]]) -> list[float]:
    """The stretches between the first task and the last during which no worker ran one (the
    pool drained: a run's or a batch's end, or the parent busy before it sends more work)."""
    spans = sorted(span for s in tasks.values() for span in s)
    out, reach = [], spans[0][1] if spans else 0.0
    for a, b in spans[1:]:
        if a > reach:
            out.append(a - reach)
        reach = max(reach, b)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--executor", choices=("local", "dask"), default="local")
    parser.add_argument("study", nargs="*", default=[], help="reproduce's arguments (default: none, the whole study)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        log = Path(root) / "tasks"
        log.mkdir()
        cmd = ["--db", str(Path(root) / "store.db"), "reproduce", *args.study, "--workers", str(args.workers),
               "--executor", args.executor, "--json"]
        # The checkout's delibctl, as run.py's study section times it.
        env = {**os.environ, "PYTHONPATH": str(ROOT), "DELIBCTL_OCCUPANCY_LOG": str(log)}
        if args.executor == "dask":
            preload = Path(root) / "occupancy_preload.py"
            preload.write_text(DASK_PRELOAD)
            env["DASK_DISTRIBUTED__WORKER__PRELOAD"] = json.dumps([str(preload)])
        done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(cmd), str(log)], capture_output=True,
                              text=True, cwd=ROOT, env=env, check=False)
        if done.returncode != 0:
            raise SystemExit(f"reproduce failed: {done.stderr[-2000:]}")
        run = json.loads(done.stdout.strip().splitlines()[-1])
        rows = {f.name: [line.split() for line in f.read_text().splitlines()] for f in log.iterdir()}
    spans = {pid: sorted((float(a), float(b)) for a, b, _, _ in r) for pid, r in rows.items()}
    thread_cpu = sum(float(c) for r in rows.values() for _, _, c, _ in r)
    waited = sum(float(w) for r in rows.values() for _, _, _, w in r)
    start, end = run["start"], run["end"]
    wall = end - start
    busy = sum(b - a for s in spans.values() for a, b in s)
    gaps = [s[k + 1][0] - s[k][1] for s in spans.values() for k in range(len(s) - 1)]
    seconds = occupancy(spans, start, end, args.workers)
    print(f"reproduce {' '.join(args.study) or '(the whole default study)'} --workers {args.workers} "
          f"--executor {args.executor}: "
          f"{wall:.1f} s; parent {run['parent_cpu']:.1f} s CPU, workers {run['workers_cpu']:.1f} s CPU")
    print("workers running a task: " + ", ".join(f"{k}: {s:.1f} s ({s / wall:.1%})" for k, s in enumerate(seconds)))
    first = min(s[0][0] for s in spans.values()) - start
    last = end - max(s[-1][1] for s in spans.values())
    print(f"before the first task {first:.1f} s, after the last {last:.1f} s")
    if gaps:
        print(f"gaps between a worker's tasks: {len(gaps)}, mean {1000 * statistics.fmean(gaps):.2f} ms, "
              f"median {1000 * statistics.median(gaps):.2f} ms, longest {1000 * max(gaps):.0f} ms, "
              f"total {sum(gaps):.1f} s")
    idle = sorted(idle_stretches(spans), reverse=True)
    if idle:
        print(f"no worker busy between the first task and the last: {len(idle)} stretches, "
              f"{sum(idle):.2f} s; {sum(1 for d in idle if d >= 0.005)} of 5 ms or more, the longest "
              + ", ".join(f"{1000 * d:.0f}" for d in idle[:5]) + " ms")
    print(f"workers' tasks: {sum(len(s) for s in spans.values())} tasks, {busy:.1f} s running, "
          f"{thread_cpu:.1f} s of their threads' CPU ({thread_cpu / busy:.1%} of the time on a core), "
          f"{waited:.1f} s waiting for a core")


if __name__ == "__main__":
    main()
