"""The tests' ``python -m delibctl`` processes, forked from one process that has imported delibctl.

Why: a test that starts a command as its own process pays about a CPU-second of imports before
the command does anything (SQLAlchemy, numpy, typer, delibctl's own modules, alembic, rich); the
suite starts some 330 of them, which was a quarter of its CPU (docs/performance.md, "Third pass"
and "Fourth pass"). Here one server per test process imports all of that once, and each command
is a ``fork()`` of it that then runs ``python -m delibctl ARGS`` as a fresh interpreter would.

The child is a real process, so what the fault tests do to processes is unchanged: it has its own
pid, its own session when asked (``new_session``), signals and ``SIGKILL`` reach it, and its exit
status (negative for a signal) comes back as ``subprocess.Popen``'s ``returncode`` would. Before
the command starts it gets what a fresh interpreter would have:

* its stdin, stdout and stderr are the caller's pipes or files (passed over the socket);
* its working folder, and its environment replaced by the one asked for (with what importing
  delibctl sets by default, such as ``TYPER_USE_RICH``, set again);
* ``sys.path`` as ``python -m`` builds it: the working folder, ``$PYTHONPATH``, then the rest;
* ``SIGINT`` raising ``KeyboardInterrupt`` (or ignored, if the caller ignores it, as a child
  started from a script's background job inherits), ``SIGTERM`` and ``SIGCHLD`` at their
  defaults, the niceness asked for;
* new random state where a process's own would be new (numpy's global generator, the
  ``multiprocessing`` authentication key; ``random`` reseeds itself after a fork), and
  ``multiprocessing``'s notion of the starting folder;
* ``delibctl/__main__.py`` run by ``runpy`` as ``__main__`` (``sys.argv``, ``__spec__`` and so
  click's program name, and what ``multiprocessing``'s spawned workers re-import, as for
  ``python -m delibctl``); its exit (``sys.exit``, an uncaught exception's traceback and exit 1,
  a signal) is the interpreter's own, with the command's ``atexit`` handlers.

It also holds the default settings' collision knowledge already acquired (acquisition is
deterministic, so a command gets the knowledge it would have acquired, only sooner).

What it does not reproduce, and so where a test keeps a fresh interpreter: a test about start-up
itself (what an import loads, the console script, the README's commands), an environment that
takes effect at import (a plugin on ``$PYTHONPATH``, matplotlib's or dask's configuration), and
the hash seed, which forked children share: a test comparing two runs' results for equality keeps
its reference a fresh process (test_faults' References), so the two differ in hash seed as two
users' commands would. ``DELIBCTL_TEST_FRESH_PROCESSES=1`` runs every command fresh.

Run as a script, this file is the server; imported, it is the client (:func:`popen`, :func:`run`).
"""

from __future__ import annotations

import atexit
import gc
import importlib
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any, NoReturn

FRESH_ENV = "DELIBCTL_TEST_FRESH_PROCESSES"
REPO = Path(__file__).resolve().parents[1]
PIPE, DEVNULL = subprocess.PIPE, subprocess.DEVNULL
START_S = 120.0  # a fork and a few system calls; two minutes only on a host stalled outright

# What the server imports before it forks: everything of delibctl's (its modules import nothing
# at import time but modules), and what a command loads lazily on a fresh store. Not dask or
# distributed, whose configuration is read from the environment when they are imported.
# The lazy ones were found in a profile of the suite's children (docs/performance.md, "Fourth pass").
PRELOAD_LAZY = ("alembic.command", "alembic.config", "alembic.runtime.migration", "alembic.script",
                "sqlalchemy.dialects.sqlite", "sqlalchemy.dialects.postgresql", "psycopg",
                "rich.console", "rich.table", "rich.progress", "numpy.random", "scipy.stats", "scipy.special",
                "typer._adapters", "matplotlib.figure", "markdown_it")
NOT_PRELOADED = ("delibctl.__main__",)


# --------------------------------------------------------------------------- the server


def _preload() -> None:
    import pkgutil

    import delibctl

    for info in pkgutil.walk_packages(delibctl.__path__, "delibctl."):
        if info.name not in NOT_PRELOADED:
            importlib.import_module(info.name)
    for name in PRELOAD_LAZY:
        try:
            importlib.import_module(name)
        except ImportError:  # an optional extra not installed: the command imports it itself, or fails as it would
            pass
    # The default configuration's collision knowledge, as the first batch of a process acquires
    # it (deterministic for its settings; about 0.3 CPU-s on a slow host, and some 100 of the
    # suite's commands start a batch under those settings: 33 s of the suite's CPU in a profile,
    # docs/performance.md "Issue 30, sixth session"). A forked command then finds it in
    # acquire's cache, as a second batch in one process does; a command with other world,
    # process or knowledge settings acquires its own.
    from delibctl.config import DEFAULT
    from delibctl.deliberation.knowledge import acquire

    acquire(DEFAULT.world, DEFAULT.processes, DEFAULT.knowledge)


def _python_path(env: Mapping[str, str]) -> list[str]:
    return [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]


def _remove_folder(path: str) -> None:
    """The server's own temporary folder (the socket and its log), only if it is one."""
    folder = os.path.dirname(path)
    if os.path.basename(folder).startswith("delibctl-cmds-"):
        shutil.rmtree(folder, ignore_errors=True)


def serve(path: str) -> int:
    """Listen on the Unix socket ``path``; fork a command per connection; until stdin closes."""
    started_env = dict(os.environ)
    _preload()
    # What importing set in the environment (TYPER_USE_RICH): a fresh interpreter sets it again.
    set_by_import = {k: v for k, v in os.environ.items() if k not in started_env}
    own = set(_python_path(started_env))
    base_path = [p for p in sys.path[1:] if p not in own]  # sys.path[0] is this file's folder
    gc.freeze()  # what was imported is never collected: the children's collections skip it
    if threading.active_count() != 1:
        raise RuntimeError("the command server must be single-threaded to fork")

    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda _s, _f: None)  # wakes the select below
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    print("ready", flush=True)

    waiting: dict[int, socket.socket] = {}  # pid -> the connection its exit status goes to
    while True:
        ready, _, _ = select.select([listener, sys.stdin, wake_r], [], [])
        if sys.stdin in ready and not os.read(sys.stdin.fileno(), 4096):
            _remove_folder(path)  # the test process is gone; if it was killed, nobody else will
            return 0
        if wake_r in ready:
            os.read(wake_r, 4096)
        if listener in ready:
            conn, _ = listener.accept()
            request, fds = _receive(conn)
            pid = os.fork()
            if pid == 0:
                for fd in (wake_r, wake_w):
                    os.close(fd)
                listener.close()
                for other in waiting.values():
                    other.close()
                _become_the_command(request, fds, set_by_import, base_path)
                # Only now the caller learns the pid: as Popen returns once its child has exec'd,
                # the process is in its session, with its streams, when the test first signals it.
                _send(conn, f"pid {os.getpid()}\n")
                conn.close()
                _run_delibctl(request["args"])
            for fd in fds:
                os.close(fd)
            waiting[pid] = conn
        while waiting:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            done = waiting.pop(pid, None)
            if done is not None:
                _send(done, f"exit {os.waitstatus_to_exitcode(status)}\n")
                done.close()


def _send(conn: socket.socket, text: str) -> None:
    try:
        conn.sendall(text.encode())
    except OSError:  # the caller has gone; its child runs on, as an orphaned Popen's would
        pass


def _receive(conn: socket.socket) -> tuple[dict[str, Any], list[int]]:
    data, fds, _flags, _addr = socket.recv_fds(conn, 1 << 16, 3)
    size = int.from_bytes(data[:4], "big")
    while len(data) < 4 + size:
        more = conn.recv(1 << 16)
        if not more:
            raise EOFError("the caller hung up mid-request")
        data += more
    return json.loads(data[4:4 + size]), list(fds)


def _become_the_command(request: dict[str, Any], fds: list[int], set_by_import: Mapping[str, str],
                        base_path: list[str]) -> None:
    """In the forked child: the process state a fresh ``python -m delibctl`` would start with."""
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN if request["sigint_ignored"] else signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_IGN if request["sigterm_ignored"] else signal.SIG_DFL)
    if request["new_session"]:
        os.setsid()
    if request["nice"]:
        os.nice(request["nice"])
    for target, fd in enumerate(fds):
        os.dup2(fd, target)
    for fd in fds:
        if fd > 2:
            os.close(fd)
    cwd = request["cwd"]
    os.chdir(cwd)
    env: dict[str, str] = request["env"]
    os.environ.clear()
    os.environ.update(env)
    for key, value in set_by_import.items():
        os.environ.setdefault(key, value)
    sys.path[:] = [os.getcwd(), *_python_path(env), *base_path]
    importlib.invalidate_caches()
    if "numpy" in sys.modules:
        sys.modules["numpy"].random.seed()
    if "multiprocessing.process" in sys.modules:
        process = sys.modules["multiprocessing.process"]
        process.ORIGINAL_DIR = os.getcwd()  # type: ignore[attr-defined]
        process.current_process().authkey = os.urandom(32)  # type: ignore[attr-defined]


def _run_delibctl(args: Sequence[str]) -> NoReturn:
    """Run the command and end the process as the interpreter ends one, without tearing down
    the server's heap: a forked child's teardown touches every object the server imported
    (0.4 s of copied pages and frees, more than most commands take). What a fresh interpreter's
    end does that can be seen is done here in its order: an uncaught exception's traceback (exit
    1) or KeyboardInterrupt (death by SIGINT), a ``sys.exit`` message, waiting for non-daemon
    threads, the ``atexit`` handlers (the command's; multiprocessing's, logging's, weakref
    finalizers'), and the standard streams flushed."""
    import atexit as exits
    import runpy

    sys.argv = ["-m", *args]  # runpy sets sys.argv[0] to delibctl/__main__.py, as ``python -m`` does
    code, by_signal = 0, False
    try:
        runpy.run_module("delibctl", run_name="__main__", alter_sys=True)
    except SystemExit as stop:
        if stop.code is None:
            code = 0
        elif isinstance(stop.code, int):
            code = stop.code
        else:
            print(stop.code, file=sys.stderr)
            code = 1
    except KeyboardInterrupt:
        sys.excepthook(*sys.exc_info())  # type: ignore[arg-type]
        code, by_signal = 130, True
    except BaseException:  # noqa: BLE001 - whatever the command raises ends it, as uncaught at the top
        sys.excepthook(*sys.exc_info())  # type: ignore[arg-type]
        code = 1
    threading._shutdown()  # type: ignore[attr-defined]
    exits._run_exitfuncs()
    # The collection the interpreter's end makes: what the command left in reference cycles (a
    # SQLite connection among them, whose close checkpoints and removes its WAL file) is finalised.
    gc.collect()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            code = code or 120  # as the interpreter exits when it cannot flush
    if by_signal:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    os._exit(code)


# --------------------------------------------------------------------------- the client


class _Server:
    """This test process's command server: started at the first command, stopped at exit."""

    def __init__(self) -> None:
        self.folder = tempfile.mkdtemp(prefix="delibctl-cmds-")  # a Unix socket's path is short
        self.path = os.path.join(self.folder, "socket")
        self.log = os.path.join(self.folder, "server.log")
        env = {k: v for k, v in os.environ.items() if not k.startswith("DELIBCTL_")}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), *_python_path(os.environ)])
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen([sys.executable, __file__, self.path], stdin=PIPE, stdout=PIPE,
                                         stderr=log, env=env, cwd=REPO)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if line != b"ready\n":
            self.proc.kill()
            raise RuntimeError(f"the command server did not start: {Path(self.log).read_text()[-2000:]}")
        atexit.register(self.stop)

    def stop(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()  # the server's select sees the end and returns
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.folder, ignore_errors=True)

    def alive(self) -> bool:
        return self.proc.poll() is None


_server: _Server | None = None
_server_lock = threading.Lock()


def _the_server() -> _Server:
    global _server
    with _server_lock:
        if _server is None or not _server.alive():
            _server = _Server()
        return _server


def _fd_for(spec: Any, inherited: int, *, reading: bool, ours: list[int], theirs: list[int]) -> tuple[int, int | None]:
    """The fd the child gets for one of its standard streams, and the caller's end of a pipe."""
    if spec is None:
        return inherited, None
    if spec == DEVNULL:
        fd = os.open(os.devnull, os.O_RDWR)
        theirs.append(fd)
        return fd, None
    if spec == PIPE:
        r, w = os.pipe()
        child, mine = (r, w) if reading else (w, r)
        theirs.append(child)
        ours.append(mine)
        return child, mine
    if isinstance(spec, int):
        return spec, None
    return spec.fileno(), None


class Child:
    """What the tests use of ``subprocess.Popen``, for a command the server forked."""

    def __init__(self, args: Sequence[str], *, stdin: Any = None, stdout: Any = None, stderr: Any = None,
                 env: Mapping[str, str] | None = None, cwd: str | os.PathLike[str] | None = None,
                 text: bool = False, new_session: bool = False, nice: int = 0, terminal: bool = False) -> None:
        self.args = list(args)
        self.returncode: int | None = None
        ours: list[int] = []
        theirs: list[int] = []
        fd0, w0 = _fd_for(stdin, 0, reading=True, ours=ours, theirs=theirs)
        fd1, r1 = _fd_for(stdout, 1, reading=False, ours=ours, theirs=theirs)
        fd2, r2 = _fd_for(stderr, 2, reading=False, ours=ours, theirs=theirs)
        request = {
            "args": self.args[3:],  # after sys.executable -m delibctl
            "env": dict(os.environ if env is None else env),
            "cwd": os.fspath(cwd) if cwd is not None else os.getcwd(),
            "new_session": new_session, "nice": nice,
            # A command typed at a terminal has both at their defaults; otherwise the child inherits ours.
            "sigint_ignored": not terminal and signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
            "sigterm_ignored": not terminal and signal.getsignal(signal.SIGTERM) is signal.SIG_IGN,
        }
        payload = json.dumps(request).encode()
        self._conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._buffer = b""
        try:
            self._conn.connect(_the_server().path)
            socket.send_fds(self._conn, [len(payload).to_bytes(4, "big") + payload], [fd0, fd1, fd2])
            word, value = self._line(START_S).split()  # TimeoutExpired if the server hangs: never a silent wait
            if word != "pid":  # it ended before it could run the command
                raise RuntimeError(f"the command server's child ended ({value}) before it started {self.args[3:]}")
            self.pid = int(value)
        finally:
            for fd in theirs:
                os.close(fd)

        def wrap(fd: int | None, mode: str) -> IO[Any] | None:
            if fd is None:
                return None
            return open(fd, mode + ("" if text else "b"), **({"encoding": None} if text else {"buffering": -1}))

        self.stdin = wrap(w0, "w")
        self.stdout = wrap(r1, "r")
        self.stderr = wrap(r2, "r")
        self._readers: list[threading.Thread] = []
        self._read: dict[str, Any] = {}

    def _line(self, timeout: float | None) -> str:
        deadline = None if timeout is None else time.monotonic() + timeout
        while b"\n" not in self._buffer:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._conn], [], [], left)
            if not ready:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            more = self._conn.recv(4096)
            if not more:
                raise RuntimeError("the command server went away")
            self._buffer += more
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line.decode()

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                self.wait(0)
            except subprocess.TimeoutExpired:
                pass
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            word, value = self._line(timeout).split()
            assert word == "exit", word
            self.returncode = int(value)
            self._conn.close()
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.returncode is None:
            os.kill(self.pid, signum)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def communicate(self, input: Any = None, timeout: float | None = None) -> tuple[Any, Any]:
        if not self._readers:
            if self.stdin is not None:
                if input:
                    self.stdin.write(input)
                self.stdin.close()
            for name, stream in (("stdout", self.stdout), ("stderr", self.stderr)):
                if stream is not None:
                    reader = threading.Thread(target=lambda n=name, s=stream: self._read.__setitem__(n, s.read()),
                                              daemon=True)
                    reader.start()
                    self._readers.append(reader)
        deadline = None if timeout is None else time.monotonic() + timeout
        for reader in self._readers:
            reader.join(None if deadline is None else max(0.0, deadline - time.monotonic()))
            if reader.is_alive():
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        self.wait(None if deadline is None else max(0.0, deadline - time.monotonic()))
        for stream in (self.stdout, self.stderr):
            if stream is not None:
                stream.close()
        return self._read.get("stdout"), self._read.get("stderr")


def forked(args: Sequence[str]) -> bool:
    """Whether ``args`` is a command the server runs (``sys.executable -m delibctl ...``)."""
    return list(args[:3]) == [sys.executable, "-m", "delibctl"] and os.environ.get(FRESH_ENV) != "1"


def popen(args: Sequence[str], *, stdin: Any = None, stdout: Any = None, stderr: Any = None,
          env: Mapping[str, str] | None = None, cwd: str | os.PathLike[str] | None = None, text: bool = False,
          new_session: bool = False, nice: int = 0, terminal: bool = False) -> Any:
    """A started command: forked by the server if :func:`forked`, else ``subprocess.Popen``.

    ``terminal``: SIGINT and SIGTERM at their defaults, as a command typed at a terminal has them
    (not inherited from this process, which a CI script's background job may have ignoring them)."""
    if forked(args):
        return Child(args, stdin=stdin, stdout=stdout, stderr=stderr, env=env, cwd=cwd, text=text,
                     new_session=new_session, nice=nice, terminal=terminal)

    def start() -> None:
        if terminal:
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if nice:
            os.nice(nice)

    return subprocess.Popen(list(args), stdin=stdin, stdout=stdout, stderr=stderr, env=env, cwd=cwd, text=text,
                            start_new_session=new_session, preexec_fn=start if (terminal or nice) else None)  # noqa: PLW1509 - signal and nice calls only


def run(args: Sequence[str], *, input: Any = None, timeout: float | None = None, env: Mapping[str, str] | None = None,
        cwd: str | os.PathLike[str] | None = None, text: bool = True) -> subprocess.CompletedProcess[Any]:
    """``subprocess.run(args, capture_output=True, check=False)``, through :func:`popen`."""
    proc = popen(args, stdin=PIPE if input is not None else None, stdout=PIPE, stderr=PIPE, env=env, cwd=cwd,
                 text=text)
    try:
        out, err = proc.communicate(input, timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return subprocess.CompletedProcess(list(args), proc.returncode, out, err)


if __name__ == "__main__":
    sys.exit(serve(sys.argv[1]))
