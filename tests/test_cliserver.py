"""The tests' command server (tests/cliserver.py): a forked command behaves as a fresh ``python
-m delibctl`` does, seen from outside (exit status, output, files, signals, environment)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cliserver
import pytest
from faultlib import Proc, cli_env, command

FORKED, FRESH = "forked", "fresh"


def run(how: str, args: list[str], *, env: dict[str, str] | None = None, cwd: Path) -> subprocess.CompletedProcess[str]:
    argv = [sys.executable, "-m", "delibctl", *args]
    if how == FORKED:
        assert cliserver.forked(argv) or os.environ.get(cliserver.FRESH_ENV) == "1"
        return cliserver.run(argv, env=env or cli_env(), cwd=cwd, timeout=300)
    return subprocess.run(argv, capture_output=True, text=True, env=env or cli_env(), cwd=cwd, timeout=300, check=False)


def outcome(done: subprocess.CompletedProcess[str]) -> tuple[int, str, str]:
    return done.returncode, done.stdout, done.stderr


@pytest.mark.parametrize("args", [
    ["--version"],
    ["runs", "lisst"],  # a usage error: its one line names the program as `python -m delibctl`
    ["--db", "missing.db", "runs", "list"],
    ["train", "--process", "nonsense"],
])
def test_a_forked_command_says_what_a_fresh_one_says(tmp_path: Path, args: list[str]) -> None:
    assert outcome(run(FORKED, args, cwd=tmp_path)) == outcome(run(FRESH, args, cwd=tmp_path))


def test_a_forked_command_writes_what_a_fresh_one_writes_and_closes_its_store(tmp_path: Path) -> None:
    train = ["train", "--process", "binary", "--trials", "2", "--workers", "1", "--json"]
    prints = {}
    for how in (FORKED, FRESH):
        folder = tmp_path / how
        folder.mkdir()
        # The store named by the environment and relative to the working folder: both are the child's own.
        env = cli_env(DELIBCTL_DB="s.db")
        done = run(how, train, env=env, cwd=folder)
        assert done.returncode == 0, done.stderr
        assert sorted(p.name for p in folder.iterdir()) == ["s.db"]  # its WAL checkpointed and removed at exit
        prints[how] = run(how, ["db", "fingerprint"], env=env, cwd=folder).stdout
    assert prints[FORKED] == prints[FRESH] and prints[FORKED].strip()


def test_a_forked_command_is_a_process_of_its_own_that_signals_reach(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    train = ["train", "--process", "binary", "--trials", "100000", "--workers", "1"]
    proc = Proc(db, train)  # through cliserver.popen, in a session of its own
    try:
        if os.environ.get(cliserver.FRESH_ENV) != "1":
            assert isinstance(proc.popen, cliserver.Child)
        assert proc.popen.pid != os.getpid() and os.getpgid(proc.popen.pid) == proc.popen.pid
        assert proc.wait_saved(1, 120), proc.stderr
        with pytest.raises(subprocess.TimeoutExpired):
            proc.popen.wait(0.1)
        proc.signal(signal.SIGINT, group=True)  # a terminal's Ctrl-C: one line, 128 + 2
        assert proc.wait(120) == 130, proc.stderr
    finally:
        proc.kill()
    assert proc.stderr.count("\n") == 0 and proc.stderr.startswith("interrupted"), proc.stderr
    killed = cliserver.popen(command(db, *train), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             env=cli_env(), cwd=tmp_path)
    killed.kill()
    assert killed.wait(60) == -signal.SIGKILL


def test_a_killed_test_process_leaves_no_server_folder_behind(tmp_path: Path) -> None:
    """The server removes its folder itself when its test process's pipe closes: after a test
    process killed without its atexit handlers, nothing is left in the temporary folder."""
    if os.environ.get(cliserver.FRESH_ENV) == "1":
        pytest.skip(f"{cliserver.FRESH_ENV}=1: no command server is started")
    script = (
        "import os, sys, cliserver\n"
        "done = cliserver.run([sys.executable, '-m', 'delibctl', '--version'], timeout=120)\n"
        "assert done.returncode == 0, done.stderr\n"
        "print(cliserver._server.folder, flush=True)\n"
        "os._exit(0)  # as a kill would end it: no atexit, no stop()\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr
    folder = Path(done.stdout.strip())
    assert folder.name.startswith("delibctl-cmds-")
    deadline = time.monotonic() + 60  # the server sees the end of its pipe and removes the folder
    while folder.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not folder.exists(), sorted(p.name for p in folder.iterdir())
