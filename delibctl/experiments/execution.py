"""What every executor shares: the interface, chunking, a worker's job cache, the signal guard.

An executor runs trials somewhere: in this process or a pool of worker processes
(executor.py), on a dask.distributed cluster (dask_executor.py). Each imports this module and
none imports another, so the local pool never pulls in dask and dask's module never reaches
back into the pool's; :func:`delibctl.experiments.executor.make_executor` finds them by name.

The interface is ``map_ordered(fn, job, items)``: results come back in the order of
``items`` whatever order they finish in, so a parallel run is sample-for-sample identical to
a serial one; and ``submit(fn, job, item)`` for one task started now whose result is taken
later. Nothing here imports anything of delibctl's.
"""

from __future__ import annotations

import contextlib
import pickle
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any, ClassVar, Generic, TypeVar

J = TypeVar("J")
T = TypeVar("T")
R = TypeVar("R")


class Pending(Generic[R]):
    """A submitted task; ``result()`` waits for it (and raises what the task raised)."""

    def __init__(self, get: Callable[[], R]) -> None:
        self._get = get

    def result(self) -> R:
        return self._get()


class Executor:
    """Where trials run. A registered executor (executor.EXECUTORS) is built by :meth:`start`;
    what is special about one is said by its class attributes, never by its name."""

    workers = 1
    # Whether it can join a running cluster at an address (--scheduler), rather than start its own.
    takes_scheduler: ClassVar[bool] = False

    @classmethod
    def check_available(cls) -> None:
        """Raise a one-line ValueError if this executor cannot run here (a missing extra, say):
        called before any work, so a command refuses at once rather than half-way through."""

    @classmethod
    def start(cls, workers: int, scheduler: str | None = None) -> Executor:
        """The executor for ``workers`` workers (and ``scheduler``, if it takes one)."""
        raise NotImplementedError

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        raise NotImplementedError

    def submit(self, fn: Callable[[J, T], R], job: J, item: T) -> Pending[R]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----------------------------------------------------------------------------- signals

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Held while an executor's workers are started or stopped, so that no handler can raise
# half-way through: the stop signals, and SIGALRM, with which the CLI raises again an interrupt
# Python dropped (cli/signals.py, stop_signals).
HELD_SIGNALS = (*STOP_SIGNALS, *((signal.SIGALRM,) if hasattr(signal, "SIGALRM") else ()))


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """The signals of HELD_SIGNALS held pending in this thread for the block (then delivered).

    Threads and processes started inside the block inherit the mask: that is how a pool's
    workers and dask's event loop are kept from taking a signal that is the parent's to act on.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover  (Windows)
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


# ----------------------------------------------------------------------------- a worker's job

_JOBS: dict[Any, Any] = {}  # in a worker: the job of the map it is serving, by the map's token


def job_of(token: Any, payload: bytes) -> Any:
    """The map's job in a worker: unpickled at the worker's first chunk of the map, then kept
    until a chunk of another map arrives (every chunk carries the pickled job, so any worker can
    run any chunk)."""
    job = _JOBS.get(token)
    if job is None:
        _JOBS.clear()
        job = _JOBS[token] = pickle.loads(payload)
    return job


# ----------------------------------------------------------------------------- chunking


def chunk_size(remaining: int, workers: int, largest: int, split: int) -> int:
    """Items in the next task: at most ``largest``, shrinking to 1 as the map nears its end.

    Guided scheduling: ``1/split`` of each worker's share of what remains, so early tasks are
    big enough that the per-task overhead (a message each way, some pickling) is negligible and
    the last ones are single trials, which keeps every worker busy up to a run's end (trials
    take from a few to ~60 ms). A smaller ``split`` makes fewer, bigger tasks on the way to the
    end. Each executor says its own ``largest`` and ``split`` (what a task costs it differs).
    """
    return max(1, min(largest, remaining // (split * max(1, workers))))


def make_chunks(items: list[T], workers: int, largest: int, split: int) -> list[list[T]]:
    """``items`` cut into consecutive tasks of :func:`chunk_size` (the order kept)."""
    chunks: list[list[T]] = []
    k = 0
    while k < len(items):
        size = chunk_size(len(items) - k, workers, largest, split)
        chunks.append(items[k : k + size])
        k += size
    return chunks
