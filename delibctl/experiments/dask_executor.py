"""Trials on a dask.distributed cluster: a LocalCluster of our own, or one joined by address.

The same interface as the local pool (executor.py): ``map_ordered`` sends the items in chunks
(``make_chunks``, bigger than the pool's), at most ``4 * workers`` chunks in flight, and yields
the results in the order of the items, so a study run on dask stores exactly what the pool
stores; only the parent writes the store. Every chunk carries the map's job (config, plan,
profiles, knowledge: 23-40 kB pickled, once per map), which a worker unpickles at its first
chunk of the map, as the pool's do. No chunk depends on another task: dask places a task where
its dependencies are, and while the job was a task of its own, the chunks queued on the one
worker holding it, the other idle for up to 0.8 s at a time (docs/performance.md, evening of
2026-12-21). Nor on scattered data, which a worker that joins or is lost would not have.

A worker that dies (killed, out of memory, its machine gone) costs nothing but time: the
scheduler hands the tasks it held to the others (a LocalCluster's nanny also starts a new
worker), and since a trial depends only on its seed, the redone chunk's results are the same.

Imported only when ``--executor dask`` is chosen: ``import delibctl`` never imports dask.
"""

from __future__ import annotations

import itertools
import logging
import pickle
import uuid
from multiprocessing import resource_tracker
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from delibctl.experiments.executor import Executor, Pending, _signals_held, job_of, make_chunks

J = TypeVar("J")
T = TypeVar("T")
R = TypeVar("R")

EXTRA_MISSING = "--executor dask: needs the dask extra: pip install 'delibctl[dask]'"
CONNECT_S = 5.0  # an unreachable scheduler is an error after this long, not a hang
CLOSE_S = 10.0  # a LocalCluster's workers are killed if they have not left by then
KEY_PREFIX = "delibctl-trials"  # the chunks' task keys (what a dashboard shows)
# A LocalCluster's scheduler, nannies and client run in our parent, on the very cores the trials
# run on, and every task costs them (update_graph, the result's gather) and the worker's event
# loop CPU: ~20 ms of CPU a task in all on this project's 2-core machine, against the pool's ~2.
# So fewer, bigger tasks than the pool's: up to 64 trials, each taking half a worker's share of
# what remains (the pool: a quarter), still shrinking to single trials at a map's end. On the
# whole default study that is 371 tasks instead of 1,131 with chunks of 16, and the workers'
# wait for a core falls by ~40% (docs/performance.md, evening of 2026-12-21).
LARGEST_CHUNK = 64
SPLIT = 2
# The cluster we start runs without the workers' statistical profiler: it samples the trial's
# stack every 10 ms, holding the GIL, for a dashboard we do not open. Its five servers (the
# scheduler and two nannies in our parent, the workers) also wake on their own: the event loop's
# latency tick every 20 ms, the system monitor (CPU, memory, network, disk for the dashboard)
# every 500 ms, the memory monitor every 100 ms. Idle, a 2-worker cluster with dask's defaults
# burnt 0.107 of a core, 5% of this 2-core machine and all of it out of the trials'; with the
# tick at 1 s, the system monitor at 5 s and the memory monitor at 1 s, 0.019
# (benchmarks/run.py's dask section measures both). Only diagnostics slow down, and the memory
# limits act within a second instead of a tenth (a whole evaluate peaks near 150 MB of RSS).
LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


class DaskUnavailable(ValueError):
    """dask.distributed is not installed, the cluster cannot be reached, or it gave up on a
    task (one line)."""


def require_distributed() -> Any:
    """The ``distributed`` module, or :class:`DaskUnavailable` naming the extra to install."""
    try:
        import distributed
    except ImportError:
        raise DaskUnavailable(EXTRA_MISSING) from None
    return distributed


def _run_chunk(fn: Callable[[Any, Any], Any], token: str, payload: bytes, items: list[Any]) -> list[Any]:
    job = job_of(token, payload)
    return [fn(job, item) for item in items]


class DaskExecutor(Executor):
    """Trials on dask: ``scheduler`` None starts a LocalCluster of ``workers`` processes (one
    thread each: a trial holds the GIL throughout), else the cluster at that address is joined
    and its workers' threads are the executor's ``workers``."""

    largest_chunk = LARGEST_CHUNK
    split = SPLIT
    local_config = LOCAL_CONFIG

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        distributed = require_distributed()
        self._killed_worker: type[Exception] = distributed.KilledWorker
        self._cluster: Any = None
        self._client: Any = None
        # A map's token names its tasks and the job a worker keeps: unique across every client
        # of a shared cluster (process ids repeat across machines), so no worker runs a chunk
        # with another map's job.
        self._id = uuid.uuid4().hex[:12]
        self._maps = itertools.count()
        # Made with the stop signals blocked, as the pool is: the threads dask starts here (its
        # event loop's) inherit the mask, so a SIGINT or SIGTERM is taken by the main thread at
        # once; and so do a LocalCluster's worker processes (the mask survives their exec),
        # which never see a terminal's Ctrl-C to the process group. The parent stops them:
        # the nanny asks each to leave and kills it after CLOSE_S. multiprocessing's resource
        # tracker is started first: starting it unblocks both signals in the thread that does.
        resource_tracker.ensure_running()
        with _signals_held():
            try:
                if scheduler is None:
                    import dask

                    with dask.config.set(self.local_config):  # the nannies pass it to the workers
                        self._cluster = distributed.LocalCluster(
                            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=None,
                            # CRITICAL, not ERROR: on an interrupt the workers can outlive the
                            # scheduler by a heartbeat and log that at ERROR, a second line
                            # after the interrupt's one; a task's own failure reaches us as
                            # its exception, so nothing the user needs is hidden.
                            silence_logs=logging.CRITICAL,
                        )
                    self._client = distributed.Client(self._cluster, set_as_default=False)
                else:
                    self._client = _join(distributed, scheduler)
            except BaseException:
                self._close()
                raise
        self.workers = workers if scheduler is None else max(1, sum(self._client.nthreads().values()))

    def map_ordered(self, fn: Callable[[J, T], R], job: J, items: Iterable[T]) -> Iterator[R]:
        items = list(items)
        if not items:
            return
        client = self._client
        token = f"{self._id}-{next(self._maps)}"
        payload = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        chunks = enumerate(make_chunks(items, self.workers, self.largest_chunk, self.split))
        pending: deque[Any] = deque()

        def send(k: int, chunk: list[T]) -> None:
            key = f"{KEY_PREFIX}-{token}-{k}"
            pending.append(client.submit(_run_chunk, fn, token, payload, chunk, key=key, pure=False))

        try:
            for k, chunk in itertools.islice(chunks, 4 * self.workers):
                send(k, chunk)
            while pending:
                results = self._result(pending.popleft())
                nxt = next(chunks, None)
                if nxt is not None:
                    send(*nxt)
                yield from results
        finally:  # done, or abandoned (an error, an interrupt): nothing of this map is still wanted
            if self._client is not None:  # (an abandoned map may be collected after close)
                client.cancel(list(pending))

    def submit(self, fn: Callable[[J, T], R], job: J, item: T) -> Pending[R]:
        future = self._client.submit(fn, job, item, pure=False)
        return Pending(lambda: self._result(future))

    def _result(self, future: Any) -> Any:
        """The task's result; what it raised is raised here, as from the pool. A task whose
        workers kept dying (dask gives up after distributed.scheduler.allowed-failures, 3 by
        default) is one line, not dask's traceback: a trial that kills every worker it runs on
        (out of memory, say) is not survived by running it again."""
        try:
            return future.result()
        except self._killed_worker as exc:
            raise DaskUnavailable(f"dask gave up on a task whose workers kept dying ({exc})") from None

    def close(self) -> None:
        with _signals_held():  # a signal now would leave the cluster half stopped
            self._close()

    def _close(self) -> None:
        client, cluster, self._client, self._cluster = self._client, self._cluster, None, None
        if client is not None:
            client.close(timeout=CLOSE_S)
        if cluster is not None:
            cluster.close(timeout=CLOSE_S)
            # The resource tracker the workers' start needed would outlive us by a moment (it
            # leaves when our end of its pipe closes, at exit) and no one might reap it: stop it
            # now. (Private in CPython 3.11-3.13, hence the care; the next spawn restarts it.)
            stop = getattr(resource_tracker._resource_tracker, "_stop", None)
            if stop is not None:
                stop()


def _join(distributed: Any, address: str) -> Any:
    """A client of the scheduler at ``address`` that has a worker, or one line saying why not."""
    try:
        client = distributed.Client(address, timeout=CONNECT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        # ValueError: an address dask cannot parse; OSError/TimeoutError: nobody answers there.
        reason = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise DaskUnavailable(f"--scheduler: cannot reach a dask scheduler at {address} ({reason})") from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_S)
    except (OSError, TimeoutError):
        client.close()
        raise DaskUnavailable(f"--scheduler: the dask scheduler at {address} has no workers") from None
    return client
