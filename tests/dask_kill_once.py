"""A dask worker preload for tests/test_dask.py (``dask worker --preload tests/dask_kill_once.py``).

The first chunk of trials any worker of the cluster starts kills that worker with SIGKILL, as
an out-of-memory killer or a lost machine would, mid-task: the chunk was taken and never
answered. Once per cluster: the worker that kills itself first creates the file named by
$DELIBCTL_TEST_KILL_MARKER (O_EXCL, so exactly one wins), and the file tells the test it
happened. Deterministic: no timing is involved.
"""

from __future__ import annotations

import os
import signal
from typing import Any

from distributed import WorkerPlugin

from delibctl.experiments.dask_executor import KEY_PREFIX

MARKER_ENV = "DELIBCTL_TEST_KILL_MARKER"


class KillOnce(WorkerPlugin):
    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        if finish != "executing" or not str(key).startswith(KEY_PREFIX):
            return
        try:
            fd = os.open(os.environ[MARKER_ENV], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return  # another worker was killed already
        os.write(fd, f"{os.getpid()} {key}\n".encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)


async def dask_setup(worker: Any) -> None:
    await worker.plugin_add(KillOnce(), name="delibctl-kill-once")
