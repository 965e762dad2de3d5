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
import statistics
import tempfile
from pathlib import Path

from run import run_study, task_log  # (this script's folder is on sys.path when it is run)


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
        # The checkout's delibctl, as run.py's study section times it; the workers log their tasks.
        run = run_study(Path(root), args.study, args.workers, "occupancy", args.executor, log_tasks=True)
        assert run.log is not None
        rows = task_log(run.log)
    spans = {pid: sorted((a, b) for a, b, _, _ in r) for pid, r in rows.items()}
    thread_cpu = run.task_cpu
    waited = sum(w for r in rows.values() for _, _, _, w in r)
    start, end = run.start, run.end
    wall = run.wall
    busy = sum(b - a for s in spans.values() for a, b in s)
    gaps = [s[k + 1][0] - s[k][1] for s in spans.values() for k in range(len(s) - 1)]
    seconds = occupancy(spans, start, end, args.workers)
    print(f"reproduce {' '.join(args.study) or '(the whole default study)'} --workers {args.workers} "
          f"--executor {args.executor}: "
          f"{wall:.1f} s; parent {run.parent_cpu:.1f} s CPU, workers {run.workers_cpu:.1f} s CPU")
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
