"""Whole-process wall time of ``delibctl reproduce --quick`` on the local pool against dask.

Each repetition runs both, alternating (local, dask, local, dask, ...) so that whatever else
the machine is doing falls on both alike, each on a fresh store in a fresh folder; the times
are of the whole process (Python start, imports, a LocalCluster's start and stop included).
The fingerprints (``delibctl db fingerprint --json``) of every store must be equal. Also timed
apart: a LocalCluster of the same workers started and closed with nothing to do. With
``--join``, a third executor: ``dask --scheduler`` on a ``dask scheduler`` and ``dask worker``
(``--workers`` processes of one thread) started once beforehand, as a standing cluster is.

    python benchmarks/bench_dask.py [--repetitions 3] [--workers 2] [--join] [-- REPRODUCE_ARGS]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def delibctl(db: Path, *args: str) -> tuple[float, str]:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "delibctl", "--db", str(db), *args], capture_output=True,
                          text=True, check=False, cwd=db.parent)
    elapsed = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {done.returncode}: {done.stderr[-2000:]}")
    return elapsed, done.stdout


def cluster_start_stop(workers: int) -> float:
    code = ("import time; t = time.perf_counter()\n"
            "from delibctl.experiments.dask_executor import DaskExecutor\n"
            f"DaskExecutor({workers}).close(); print(time.perf_counter() - t)")
    script = f"if __name__ == '__main__':\n    exec({code!r})"  # spawned workers re-import __main__
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1])


def standing_cluster(workers: int) -> tuple[str, list[subprocess.Popen[bytes]]]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet),
             subprocess.Popen([dask, "worker", address, "--nworkers", str(workers), "--nthreads", "1",
                               "--host", "127.0.0.1", "--no-dashboard"], **quiet)]
    from distributed import Client

    with Client(address, timeout=60) as client:
        client.wait_for_workers(workers, timeout=60)
    return address, procs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--join", action="store_true", help="also time --scheduler on a standing cluster")
    parser.add_argument("study", nargs="*", default=["--quick"], help="reproduce's arguments (default --quick)")
    args = parser.parse_args()
    wheres = {"local": ["--workers", str(args.workers)], "dask": ["--workers", str(args.workers), "--executor", "dask"]}
    procs: list[subprocess.Popen[bytes]] = []
    if args.join:
        address, procs = standing_cluster(args.workers)
        wheres["joined"] = ["--executor", "dask", "--scheduler", address]
    times: dict[str, list[float]] = {name: [] for name in wheres}
    prints = set()
    try:
        with tempfile.TemporaryDirectory() as root:
            for k in range(args.repetitions):
                for name, where in wheres.items():
                    folder = Path(root) / f"{name}-{k}"
                    folder.mkdir()
                    db = folder / "store.db"
                    elapsed, _ = delibctl(db, "reproduce", *args.study, "--json", *where)
                    times[name].append(elapsed)
                    prints.add(delibctl(db, "db", "fingerprint", "--json")[1])
                    print(f"{name} #{k + 1}: {elapsed:.2f} s", flush=True)
    finally:
        for proc in reversed(procs):
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(30)
    starts = [cluster_start_stop(args.workers) for _ in range(args.repetitions)]
    medians = {name: statistics.median(t) for name, t in times.items()}
    print(json.dumps({"study": args.study, "times_s": times, "median_s": medians,
                      "overhead": {n: round(m / medians["local"] - 1, 4) for n, m in medians.items() if n != "local"},
                      "cluster_start_stop_s": [round(s, 2) for s in starts],
                      "fingerprints_equal": len(prints) == 1}, indent=2))


if __name__ == "__main__":
    main()
