"""Where trials run: in this process or in a pool of worker processes; and which executor runs them.

The interface (``map_ordered``, ``submit``) and what every executor shares are in execution.py.
A distributed engine takes the pool's place behind the same methods (dask_executor.py):
:func:`make_executor` chooses by name, through :data:`EXECUTORS`, which loads an executor's
module only when it is asked for, so this module never imports dask_executor.py (nor it this).

Signals are the parent's business: a pool's workers ignore SIGINT (a terminal's Ctrl-C goes to
the whole process group) and SIGTERM, so an interrupted command commits what finished, marks
its run and then stops its workers, none of which dies half-way through a message on the
pool's pipes or prints a traceback (see "stopping" below).
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import multiprocessing as mp
import multiprocessing.pool as mp_pool
import os
import pickle
import signal
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from delibctl.experiments.execution import (
    HELD_SIGNALS,
    STOP_SIGNALS,
    Executor,
    Pending,
    job_of,
    make_chunks,
    signals_held,
)
from delibctl.registry import Registry

__all__ = ["EXECUTORS", "Executor", "Pending", "PoolClosed", "PoolExecutor", "SerialExecutor", "default_workers",
           "make_executor", "scheduler_executors"]

J = TypeVar("J")
T = TypeVar("T")
R = TypeVar("R")


class SerialExecutor(Executor):
    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        for item in items:
            yield fn(job, item)

    def submit(self, fn: Callable[[J, T], R], job: J, item: T) -> Pending[R]:
        try:
            value = fn(job, item)  # at once: there is nobody else to run it
        except Exception as exc:  # raised by result(), as a pool's task would be
            error = exc

            def fail() -> R:
                raise error

            return Pending(fail)
        return Pending(lambda: value)


class PoolClosed(Exception):
    """What a task says that a pool's worker had not finished when its executor was closed."""


_CLOSING: Any = None  # in a worker: the parent's flag, set once it is closing the pool


def _closing() -> bool:
    return _CLOSING is not None and bool(_CLOSING.value)


def _call(task: tuple[Callable[[Any, Any], Any], Any, Any]) -> Any:
    if _closing():
        raise PoolClosed
    fn, job, item = task
    return fn(job, item)


def _call_chunk(task: tuple[Callable[[Any, Any], Any], tuple[int, int], bytes, list[Any]]) -> list[Any]:
    """Run one chunk of items in a worker; the job is unpickled once per map, not per item."""
    fn, token, payload, items = task
    job = job_of(token, payload)
    results = []
    for item in items:
        if _closing():  # the rest of the chunk is no longer wanted
            raise PoolClosed
        results.append(fn(job, item))
    return results


# ----------------------------------------------------------------------------- stopping
#
# multiprocessing.Pool cannot survive a worker that dies on its own: one that dies holding the
# pool's queue locks, or half-way through a message, leaves Pool.terminate waiting for ever
# (and a signal handler in a worker can miss a signal that lands just before it blocks). So a
# worker ignores SIGINT and SIGTERM altogether, a Ctrl-C of the whole process group included,
# and the parent stops its pool without a signal: (1) it sets the shared flag, and every task
# not yet finished returns PoolClosed at its next item (a trial at most); (2) it waits for them
# all; (3) the pool, idle, is closed: each worker leaves at the end-of-work message the pool
# sends it. A worker that is not gone GRACE_S later (stuck: it never should be) is killed, and
# if (2) gave up (a worker killed from outside never returns its task) so are all of them.

DRAIN_S = 10.0
GRACE_S = 5.0
POLL_S = 0.005  # how often (2) looks at the tasks' results


def _quiet_worker(closing: Any) -> None:
    """A worker's first act: ignore SIGINT and SIGTERM, which are the parent's to act on.

    The worker starts with both blocked (it was forked while the parent held them), so none
    can land before this has run.
    """
    global _CLOSING
    _CLOSING = closing
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_SIGNALS)


def _watchdog(pool: Any, closed: threading.Event) -> None:
    """Kill the pool's workers still there GRACE_S after it began to close."""
    if not closed.wait(GRACE_S):
        _kill_workers(pool)


def _kill_workers(pool: Any) -> None:
    # The pool's worker thread would fork a replacement for each worker killed, and a
    # replacement ignores SIGTERM, so Python's exit (multiprocessing joins its children) would
    # wait for it for ever: told to stop first, the thread forks none once its loop has seen it,
    # and one forked just before is killed the second time round.
    handler = pool._worker_handler
    handler._state = mp_pool.TERMINATE
    for _ in range(2):
        for worker in list(pool._pool):  # the pool's workers (multiprocessing keeps them there)
            if worker.exitcode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(worker.pid, signal.SIGKILL)
        if handler is not threading.current_thread():
            handler.join(GRACE_S)  # its loop looks at the state every 0.1 s


# The pool's. A task costs a message each way and the worker's gap between two tasks: 1.8-2.7 ms
# median on this project's 2-core machine, the result's pickling included. Chunks of 8 rather
# than 4 kept both workers busy 94.0-94.6% of a whole default study against 92.9-93.4%
# (docs/performance.md); a chunk's finished trials are what an interrupt can discard.
LARGEST_CHUNK = 8
# Guided scheduling hands each task 1/SPLIT of a worker's share of what remains.
SPLIT = 4


class PoolExecutor(Executor):
    """A process pool kept for the executor's life, so a study pays its start-up once: the
    ``local`` executor (one worker is this process, no pool)."""

    largest_chunk = LARGEST_CHUNK
    split = SPLIT

    @classmethod
    def start(cls, workers: int, scheduler: str | None = None) -> Executor:
        # A pool of one would only add a message each way to every trial.
        return SerialExecutor() if workers <= 1 else cls(workers)

    def __init__(self, workers: int) -> None:
        self.workers = workers
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self._closing = ctx.RawValue("b", 0)  # shared with the workers, read between items
        self._unfinished: weakref.WeakSet[Any] = weakref.WeakSet()  # tasks sent out (see close)
        self._pool: Any = None
        # Made with the stop signals blocked: the workers inherit the mask (see _quiet_worker)
        # and so do the pool's threads, which fork any replacement worker. A pool left open
        # (its owner interrupted before its ``with``) is still closed, by us, at exit: the
        # pool's own finalizer would SIGTERM the workers, which ignore it, and wait for ever.
        with signals_held():
            self._pool = ctx.Pool(workers, _quiet_worker, (self._closing,))
            atexit.register(self.close)

    def _send(self, fn: Callable[[Any], Any], task: Any) -> Any:
        result = self._pool.apply_async(fn, (task,))
        self._unfinished.add(result)
        return result

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        # Items go out in chunks, at most ``window`` chunks in flight (so results never pile up
        # in memory faster than the parent takes them); the job (config, plan, profiles: tens of
        # kB for a coordinator) is pickled once per map and unpickled once per worker.
        items = list(items)
        if not items:
            return
        chunks = make_chunks(items, self.workers, self.largest_chunk, self.split)
        token = (os.getpid(), next(_TOKENS))
        payload = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        pending: deque[Any] = deque()
        todo = iter(chunks)
        window = 4 * self.workers
        for chunk in itertools.islice(todo, window):
            pending.append(self._send(_call_chunk, (fn, token, payload, chunk)))
        while pending:
            results = pending.popleft().get()
            following = next(todo, None)
            if following is not None:
                pending.append(self._send(_call_chunk, (fn, token, payload, following)))
            yield from results

    def submit(self, fn: Callable[[J, T], R], job: J, item: T) -> Pending[R]:
        return Pending(self._send(_call, (fn, job, item)).get)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        atexit.unregister(self.close)
        with signals_held():  # a signal now would leave the pool half stopped
            self._closing.value = 1  # (1)
            until = time.monotonic() + DRAIN_S
            unfinished = list(self._unfinished)
            # (2), by polling the results' flags, never waiting on their events: a signal that
            # landed as this thread took an event's lock (inside Event.wait's ``with``, after the
            # acquire, before the block) left that lock held for ever, and a wait on it would
            # never return (seen in a stress run: a `train` outlived SIGTERM).
            while not all(result.ready() for result in unfinished) and time.monotonic() < until:
                time.sleep(POLL_S)
            if not all(result.ready() for result in unfinished):
                # A worker killed from outside never returned its task, and may have taken the
                # pool's locks with it: kill the others, give multiprocessing's terminate
                # GRACE_S and otherwise leave the pool be (its threads are daemons).
                _kill_workers(pool)
                stopper = threading.Thread(target=pool.terminate, daemon=True)
                stopper.start()
                stopper.join(GRACE_S)
                return
            closed = threading.Event()
            watchdog = threading.Thread(target=_watchdog, args=(pool, closed), daemon=True)
            watchdog.start()
            try:
                pool.close()  # (3)
                pool.join()
            finally:
                closed.set()
                watchdog.join()


_TOKENS = itertools.count()


def default_workers() -> int:
    return os.cpu_count() or 1


# What --executor takes: a name to "module:Class" (an Executor subclass), loaded only when it is
# asked for (dask's module, and dask, only by ``--executor dask``); a third party registers its
# own through the entry-point group ``delibctl.executors``, as for processes (registry.py).
EXECUTORS = Registry("executor", "delibctl.executors", {
    "local": "delibctl.experiments.executor:PoolExecutor",
    "dask": "delibctl.experiments.dask_executor:DaskExecutor",
})


def executor_class(name: str, option: str | None = "--executor") -> type[Executor]:
    """The executor registered as ``name``; the one-line RegistryError (a ValueError) if none is."""
    cls: type[Executor] = EXECUTORS.load(EXECUTORS.check(name, option))
    return cls


def scheduler_executors() -> str:
    """``a or b``: the executors that take --scheduler (for the error that says so)."""
    return " or ".join(n for n in EXECUTORS.names() if EXECUTORS.load(n).takes_scheduler)


def make_executor(workers: int | None, executor: str = "local", scheduler: str | None = None) -> Executor:
    """The one place that chooses where trials run: ``local`` is this process (one worker) or a
    pool of ``workers`` processes; ``dask`` a LocalCluster of ``workers`` processes or, given a
    ``scheduler`` address, the cluster there (its workers, whatever ``workers`` says)."""
    cls = executor_class(executor)
    if scheduler is not None and not cls.takes_scheduler:
        raise ValueError(f"--scheduler: only with --executor {scheduler_executors()}")
    return cls.start(default_workers() if workers is None else workers, scheduler)
