"""``--executor dask``: the same stored results as the local pool, on a LocalCluster or a cluster
joined by address, through the loss of a worker mid-task and through an interrupt.

Each command runs as its own process (as a user runs it), and the stores are compared with
``delibctl db fingerprint --json``: equal fingerprints mean equal trials, samples, profiles and
snapshots. The external cluster is a real ``dask scheduler`` and ``dask worker`` on loopback
ports, torn down by the fixtures.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from faultlib import Proc, cli_env, run_cli
from typer.testing import CliRunner

pytest.importorskip("distributed", reason="the dask extra (pip install 'delibctl[dask]') is not installed")

from delibctl.cli.app import app
from delibctl.experiments.batch import HOLD_AFTER_ENV
from delibctl.experiments.dask_executor import (
    EXTRA_MISSING,
    KEY_PREFIX,
    LOCAL_CONFIG,
    DaskExecutor,
    DaskUnavailable,
)

HERE = Path(__file__).resolve().parent
TRAIN = ["train", "--process", "all", "--trials", "5", "--profiles", "p", "--seed", "2", "--json"]
# A coordinator reading the profiles just learnt (its jobs carry them), then a fixed selector.
EVALUATES = [["evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "4", "--seed", "2",
              "--json"],
             ["evaluate", "--selector", "random", "--runs", "2", "--trials", "4", "--seed", "3", "--json"]]


def fingerprint(db: Path) -> dict[str, object]:
    done = run_cli(db, "db", "fingerprint", "--json")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def run_ok(db: Path, *args: str, env: dict[str, str] | None = None) -> None:
    done = run_cli(db, *args, env=env)
    assert done.returncode == 0, done.stderr[-3000:]


def run_batches(db: Path, *where: str, env: dict[str, str] | None = None) -> dict[str, object]:
    for args in (TRAIN, *EVALUATES):
        run_ok(db, *args, *where, env=env)
    return fingerprint(db)


@pytest.fixture(scope="module")
def local_fingerprint(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    return run_batches(tmp_path_factory.mktemp("local") / "local.db", "--workers", "2")


# --------------------------------------------------------------------------- an external cluster


@contextlib.contextmanager
def port_nobody_listens_on() -> Iterator[int]:
    """A loopback port held bound (not listening) while in use: no process beside the test
    (pytest -n) can take it, so a connection to it is refused."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        yield int(s.getsockname()[1])


def dask_command(role: str) -> list[str]:
    script = Path(sys.executable).with_name("dask")
    if script.exists():
        return [str(script), role]
    return [sys.executable, "-m", f"distributed.cli.dask_{role}"]  # pragma: no cover


class Cluster:
    """A ``dask scheduler`` and a ``dask worker`` of two processes (one thread each) on 127.0.0.1."""

    def __init__(self, folder: Path, *worker_args: str, env: dict[str, str] | None = None) -> None:
        # Port 0: the scheduler takes a free port itself and writes its address to a file, so a
        # test running beside it (pytest -n) can never take the port between a probe and the bind.
        where = folder / "scheduler.json"
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
        self.procs = [subprocess.Popen([*dask_command("scheduler"), "--host", "127.0.0.1", "--port", "0",
                                        "--scheduler-file", str(where), "--no-dashboard"],
                                       **quiet)]  # type: ignore[call-overload]
        self.address = self._address(where)
        self.procs.append(subprocess.Popen(
            [*dask_command("worker"), self.address, "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
             "--no-dashboard", *worker_args], env=env, **quiet))  # type: ignore[call-overload]
        from distributed import Client

        with Client(self.address, timeout=60, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)

    def _address(self, where: Path, deadline_s: float = 60.0) -> str:
        """The scheduler's address, once it has written its file (or it has died: the test fails)."""
        end = time.monotonic() + deadline_s
        while time.monotonic() < end and self.procs[0].poll() is None:
            try:
                address = json.loads(where.read_text(encoding="utf-8"))["address"]
            except (OSError, ValueError, KeyError):  # not written yet, or half written
                time.sleep(0.05)
                continue
            assert isinstance(address, str) and address.startswith("tcp://127.0.0.1:"), address
            return address
        self.close()
        raise AssertionError(f"the dask scheduler wrote no address to {where} (exit code {self.procs[0].poll()})")

    def close(self) -> None:
        for proc in reversed(self.procs):  # the workers first, then their scheduler
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.fixture
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Cluster]]:
    made: list[Cluster] = []

    def make(*worker_args: str, env: dict[str, str] | None = None) -> Cluster:
        made.append(Cluster(tmp_path_factory.mktemp("cluster"), *worker_args, env=env))
        return made[-1]

    yield make
    for c in made:
        c.close()


# --------------------------------------------------------------------------- identical results


def test_train_and_evaluate_on_a_local_cluster_store_what_the_pool_stores(
        tmp_path: Path, local_fingerprint: dict[str, object]) -> None:
    assert run_batches(tmp_path / "dask.db", "--workers", "2", "--executor", "dask") == local_fingerprint


def chunks_computed_by(address: str) -> int:
    """How many of our chunks (tasks keyed KEY_PREFIX) the scheduler at ``address`` has seen
    computed since it started: its task prefix's cumulative count of tasks that reached memory."""
    from distributed import Client

    def count(dask_scheduler: Any) -> int:
        prefix = dask_scheduler.task_prefixes.get(KEY_PREFIX)
        return 0 if prefix is None else int(prefix.state_counts["memory"])

    with Client(address, timeout=60, set_as_default=False) as client:
        return int(client.run_on_scheduler(count))


def test_joining_a_running_scheduler_stores_what_the_pool_stores(
        tmp_path: Path, local_fingerprint: dict[str, object], cluster: Callable[..., Cluster]) -> None:
    """The training joins the scheduler $DELIBCTL_SCHEDULER names, the evaluations the one
    --scheduler names: each ran its chunks there (a command that quietly fell back to a cluster
    of its own would store the same), and the store is the pool's."""
    external = cluster()
    db = tmp_path / "joined.db"
    before = chunks_computed_by(external.address)
    run_ok(db, *TRAIN, "--executor", "dask", env=cli_env(DELIBCTL_SCHEDULER=external.address))
    trained = chunks_computed_by(external.address)
    assert trained > before, "the training ran none of its chunks on the scheduler $DELIBCTL_SCHEDULER names"
    for args in EVALUATES:
        run_ok(db, *args, "--executor", "dask", "--scheduler", external.address)
    assert chunks_computed_by(external.address) > trained, "the evaluations ran none of their chunks on --scheduler's"
    assert fingerprint(db) == local_fingerprint


def test_a_worker_killed_mid_task_is_survived_with_identical_results(
        tmp_path: Path, local_fingerprint: dict[str, object], cluster: Callable[..., Cluster]) -> None:
    """The first chunk of trials a worker starts kills it (dask_kill_once.py): the scheduler
    gives the chunk to another worker, and the store is as if nothing had happened."""
    marker = tmp_path / "killed"
    external = cluster("--preload", str(HERE / "dask_kill_once.py"), env={**os.environ, "DELIBCTL_TEST_KILL_MARKER": str(marker)})
    assert run_batches(tmp_path / "survived.db", "--executor", "dask", "--scheduler", external.address) == local_fingerprint
    assert marker.exists(), "no worker was killed: the test tested nothing"


def _square_dying_once(marker: str, item: int) -> int:
    """In a worker: item 5 kills the first worker that runs it (SIGKILL), once."""
    if item == 5:
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            pass
        else:
            os.kill(os.getpid(), signal.SIGKILL)
    return item * item


def test_the_local_cluster_redoes_the_chunk_of_a_killed_worker_in_order(tmp_path: Path) -> None:
    marker = tmp_path / "killed"
    with DaskExecutor(2) as executor:
        assert list(executor.map_ordered(_square_dying_once, str(marker), range(40))) == [i * i for i in range(40)]
    assert marker.exists()


def _burn(job: float, item: int) -> tuple[int, int]:
    end = time.thread_time() + job
    while time.thread_time() < end:
        pass
    return os.getpid(), item


def _dependencies_of_our_chunks(dask_scheduler: Any) -> list[int]:
    return [len(ts.dependencies) for key, ts in dask_scheduler.tasks.items() if str(key).startswith(KEY_PREFIX)]


def test_a_maps_chunks_wait_on_no_other_task_and_every_worker_runs_some() -> None:
    """dask places a task where the data it depends on is: chunks that depended on one task
    holding the map's job all went to the worker that held it, the other idle (up to 0.8 s at a
    time in a study). Every chunk carries the job instead, so none has a dependency."""
    with DaskExecutor(2) as executor:
        results = executor.map_ordered(_burn, 0.01, range(80))
        first = next(results)
        waiting_on = executor._client.run_on_scheduler(_dependencies_of_our_chunks)
        rest = list(results)
    assert waiting_on and set(waiting_on) == {0}
    assert [item for _, item in [first, *rest]] == list(range(80))
    assert len({pid for pid, _ in [first, *rest]}) == 2


# The periodic callbacks our LocalCluster slows (idle with dask's defaults, a 2-worker cluster
# burnt 5% of this 2-core machine: benchmarks/run.py), in milliseconds.
SLOWED = {"tick": "distributed.admin.tick.interval", "monitor": "distributed.admin.system-monitor.interval",
          "memory_monitor": "distributed.worker.memory.monitor-interval"}


def _callback_ms(dask_worker: Any) -> dict[str, float]:
    return {name: dask_worker.periodic_callbacks[name].callback_time for name in SLOWED}


def test_our_local_cluster_wakes_its_servers_at_its_own_intervals() -> None:
    """In the scheduler and the nannies (our process) and in the workers themselves, which get
    the settings through their nannies: dask's defaults are 20, 500 and 100 ms."""
    from dask.utils import parse_timedelta

    expected = {name: 1000 * parse_timedelta(str(LOCAL_CONFIG[key])) for name, key in SLOWED.items()}
    assert expected == {"tick": 1000, "monitor": 5000, "memory_monitor": 1000}
    executor = DaskExecutor(2)
    with executor:
        cluster = executor._cluster
        in_parent = [cluster.scheduler, *cluster.workers.values()]
        for server in in_parent:
            wanted = ("tick", "monitor", "memory_monitor") if server is not cluster.scheduler else ("tick", "monitor")
            assert {n: server.periodic_callbacks[n].callback_time for n in wanted} == {n: expected[n] for n in wanted}
        in_workers = executor._client.run(_callback_ms)
    assert len(in_workers) == 2
    assert all(times == expected for times in in_workers.values())


def _kill_the_worker(job: None, item: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return item


def test_a_task_that_kills_every_worker_is_one_error_not_a_hang() -> None:
    """dask retries a lost worker's task on another, but not for ever (allowed-failures)."""
    with DaskExecutor(2) as executor, pytest.raises(DaskUnavailable, match="workers kept dying"):
        list(executor.map_ordered(_kill_the_worker, None, range(3)))


@pytest.mark.slow  # ~8 s; train and evaluate on a LocalCluster (default suite) check the same equality
def test_reproduce_quick_on_dask_stores_what_the_pool_stores(tmp_path: Path) -> None:
    prints = []
    for where in (("--executor", "local"), ("--executor", "dask")):
        db = tmp_path / f"{where[1]}.db"
        run_ok(db, "reproduce", "--quick", "--workers", "2", "--json", *where)
        prints.append(fingerprint(db))
    assert prints[0] == prints[1]


# --------------------------------------------------------------------------- bad input


def test_help_and_a_local_run_never_import_dask(tmp_path: Path) -> None:
    code = ("import sys\n"
            "from delibctl.cli.app import main\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print('distributed' in sys.modules, 'dask' in sys.modules)")
    for args in (["--help"], ["--db", str(tmp_path / "l.db"), *EVALUATES[1], "--workers", "2"]):
        done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=cli_env(),
                              check=False)
        assert done.stdout.strip().splitlines()[-1] == "False False", done.stderr


runner = CliRunner()


def test_without_the_dask_extra_one_line_and_nothing_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    db = tmp_path / "none.db"
    for args in (TRAIN, EVALUATES[1], ["reproduce", "--quick"], ["report"]):
        result = runner.invoke(app, ["--db", str(db), *args, "--executor", "dask"])
        assert result.exit_code == 2, result.output
        assert result.stderr.strip() == f"error: {EXTRA_MISSING}"
    assert not db.exists()


@pytest.mark.parametrize("args, line", [
    (["--executor", "foo"], "error: --executor: unknown executor 'foo' (choose from local, dask)"),
    (["--scheduler", "tcp://127.0.0.1:1"], "error: --scheduler: only with --executor dask"),
    (["--executor", "local", "--scheduler", "tcp://127.0.0.1:1"], "error: --scheduler: only with --executor dask"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
     "error: --workers: not with --scheduler (the cluster's workers run the trials)"),
])
def test_bad_executor_options_are_one_line(tmp_path: Path, args: list[str], line: str) -> None:
    db = tmp_path / "none.db"
    for command in (TRAIN, ["reproduce", "--quick"]):
        result = runner.invoke(app, ["--db", str(db), *command, *args])
        assert (result.exit_code, result.stderr.strip()) == (2, line)
    assert not db.exists()


def test_an_unreachable_scheduler_is_one_line_within_seconds(tmp_path: Path) -> None:
    with port_nobody_listens_on() as port:
        nobody = f"tcp://127.0.0.1:{port}"
        started = time.monotonic()
        done = run_cli(tmp_path / "x.db", *TRAIN, "--executor", "dask", "--scheduler", nobody)
        assert time.monotonic() - started < 30
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --scheduler: cannot reach a dask scheduler at {nobody}")


def test_scheduler_from_the_environment_is_ignored_by_the_local_executor(tmp_path: Path) -> None:
    env = cli_env(DELIBCTL_SCHEDULER="tcp://127.0.0.1:1")
    run_ok(tmp_path / "local.db", *EVALUATES[1], "--workers", "1", env=env)


# --------------------------------------------------------------------------- interrupts


@pytest.mark.parametrize("signum, group", [
    (signal.SIGINT, True),
    pytest.param(signal.SIGTERM, False, marks=pytest.mark.slow),  # the same path as SIGINT's; ~4 s
])
def test_an_interrupt_on_dask_says_one_line_and_leaves_no_process(tmp_path: Path, signum: int, group: bool) -> None:
    """Held after 3 committed trials (the fault suite's hook), then Ctrl-C to the process group
    (the LocalCluster's workers included) or SIGTERM to delibctl alone: exit 128 + N, the
    interrupt's one line, and no worker left; the printed resume finishes the batch."""
    db = tmp_path / "stopped.db"
    args = [*TRAIN, "--name", "stopped", "--workers", "2", "--executor", "dask"]
    proc = Proc(db, args, env=cli_env(**{HOLD_AFTER_ENV: "3"}))
    assert proc.wait_held(120), proc.stderr
    proc.signal(signum, group=group)
    assert proc.wait(60) == 128 + signum
    lines = proc.err_lines
    assert len(lines) == 1 and lines[0].startswith("interrupted: 3 of 15 trials of batch 'stopped' are saved"), lines
    assert not proc.group_left()
    resume = lines[0].split("resume with: ", 1)[1].split()
    assert resume[:2] == ["delibctl", "--db"]
    run_ok(db, *resume[3:], "--executor", "dask", "--workers", "2")
    runs = run_cli(db, "runs", "list", "--json")
    assert {r["status"] for r in json.loads(runs.stdout)} == {"completed"}
