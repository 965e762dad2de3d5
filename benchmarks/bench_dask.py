"""Whole-process wall time of ``delibctl reproduce --quick`` on the local pool against dask.

Each repetition runs both, alternating (local, dask, local, dask, ...) so that whatever else
the machine is doing falls on both alike, each on a fresh store in a fresh folder; the times
are of the whole process (Python start, imports, a LocalCluster's start and stop included).
The fingerprints (``delibctl db fingerprint --json``) of every store must be equal. Also timed
apart: a LocalCluster of the same workers started and closed with nothing to do.

    python benchmarks/bench_dask.py [--repetitions 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    times: dict[str, list[float]] = {"local": [], "dask": []}
    prints = set()
    with tempfile.TemporaryDirectory() as root:
        for k in range(args.repetitions):
            for executor in times:
                folder = Path(root) / f"{executor}-{k}"
                folder.mkdir()
                db = folder / "store.db"
                elapsed, _ = delibctl(db, "reproduce", "--quick", "--workers", str(args.workers),
                                      "--executor", executor, "--json")
                times[executor].append(elapsed)
                prints.add(delibctl(db, "db", "fingerprint", "--json")[1])
                print(f"{executor} #{k + 1}: {elapsed:.2f} s", flush=True)
    starts = [cluster_start_stop(args.workers) for _ in range(args.repetitions)]
    local, dask = statistics.median(times["local"]), statistics.median(times["dask"])
    print(json.dumps({"local_s": times["local"], "dask_s": times["dask"], "local_median_s": round(local, 2),
                      "dask_median_s": round(dask, 2), "overhead": round(dask / local - 1, 4),
                      "cluster_start_stop_s": [round(s, 2) for s in starts],
                      "fingerprints_equal": len(prints) == 1}, indent=2))


if __name__ == "__main__":
    main()
