"""Where trials run: in this process or in a pool of worker processes.

One small interface, ``map_ordered(fn, job, items)``: results come back in the order of
``items`` whatever order they finish in, so a parallel run is sample-for-sample identical to
a serial one. A distributed engine can take the pool's place behind the same method.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

J = TypeVar("J")
T = TypeVar("T")
R = TypeVar("R")


class Executor:
    workers = 1

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class SerialExecutor(Executor):
    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        for item in items:
            yield fn(job, item)


_worker_state: dict[str, Any] = {}


def _init(fn: Callable[[Any, Any], Any], job: Any) -> None:
    _worker_state["fn"], _worker_state["job"] = fn, job


def _call(item: Any) -> Any:
    return _worker_state["fn"](_worker_state["job"], item)


class PoolExecutor(Executor):
    """A process pool; the job (config, plan, profiles) is sent once per map, not per item."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        items = list(items)
        if not items:
            return
        with self._ctx.Pool(self.workers, initializer=_init, initargs=(fn, job)) as pool:
            yield from pool.imap(_call, items, chunksize=1)


def default_workers() -> int:
    return os.cpu_count() or 1


def make_executor(workers: int | None) -> Executor:
    n = default_workers() if workers is None else workers
    return SerialExecutor() if n <= 1 else PoolExecutor(n)
