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

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        for item in items:
            yield fn(job, item)


def _call(task: tuple[Callable[[Any, Any], Any], Any, Any]) -> Any:
    fn, job, item = task
    return fn(job, item)


class PoolExecutor(Executor):
    """A process pool kept for the executor's life, so a study pays its start-up once."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self._pool: Any = ctx.Pool(workers)

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        # The job (config, plan, profiles: a few kB) travels with each item; imap keeps order.
        yield from self._pool.imap(_call, ((fn, job, item) for item in items), chunksize=1)

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()


def default_workers() -> int:
    return os.cpu_count() or 1


def make_executor(workers: int | None) -> Executor:
    n = default_workers() if workers is None else workers
    return SerialExecutor() if n <= 1 else PoolExecutor(n)
