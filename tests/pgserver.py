"""A throwaway PostgreSQL server a test owns: it may restart it, stop it and start it again.

Not the shared ``DELIBCTL_TEST_POSTGRES`` server (other tests use that one in parallel): a
cluster of its own, made with ``initdb`` in a temporary folder, listening on a free loopback
port, stopped and removed at the end, as .ci/run makes its server. initdb and pg_ctl refuse to
run as root, so as root they run as the ``postgres`` user (``runuser -u postgres --``), which
owns the folder.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path


def _bin_dir() -> Path | None:
    found = shutil.which("initdb")
    if found:
        return Path(found).parent
    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if os.access(Path(d) / "initdb", os.X_OK):
            return Path(d)
    return None


def why_not() -> str | None:
    """Why no server of our own can be made here (None: it can)."""
    if _bin_dir() is None:
        return "no initdb on PATH or in /usr/lib/postgresql/*/bin: cannot make a PostgreSQL server of the test's own"
    if os.getuid() == 0:
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root without a 'postgres' user to run initdb and pg_ctl as"
        if shutil.which("runuser") is None:
            return "running as root without runuser to run initdb and pg_ctl as postgres"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """One cluster: :meth:`restart` (``pg_ctl restart -m fast``), :meth:`stop`, :meth:`start`."""

    def __init__(self) -> None:
        bindir = _bin_dir()
        assert bindir is not None, why_not()
        self.bin = bindir
        self.root = Path(tempfile.mkdtemp(prefix="delibctl-pg-"))
        self.data = self.root / "data"
        self.log = self.root / "log"
        self.port = _free_port()
        self.prefix = ["runuser", "-u", "postgres", "--"] if os.getuid() == 0 else []
        if os.getuid() == 0:
            shutil.chown(self.root, "postgres")
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "--no-sync")
        self.start()

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def _run(self, tool: str, *args: str) -> None:
        done = subprocess.run([*self.prefix, str(self.bin / tool), *args], capture_output=True, text=True,
                              timeout=120, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"{tool} {' '.join(args)}: exit {done.returncode}: {done.stderr.strip()[-800:]}")

    def _ctl(self, action: str, *args: str) -> None:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._run("pg_ctl", "-D", str(self.data), "-w", "-t", "60", "-l", str(self.log), "-o", options, *args, action)

    def start(self) -> None:
        self._ctl("start")

    def stop(self) -> None:
        self._ctl("stop", "-m", "fast")

    def restart(self) -> None:
        """Stop (fast: every session ends at once, in-flight transactions rolled back), start again."""
        self._ctl("restart", "-m", "fast")

    def create_database(self, name: str) -> str:
        from sqlalchemy import create_engine

        engine = create_engine(self.url(), isolation_level="AUTOCOMMIT")
        try:
            with engine.connect() as conn:
                conn.exec_driver_sql(f'CREATE DATABASE "{name}"')
        finally:
            engine.dispose()
        return self.url(name)

    def remove(self) -> None:
        try:
            self._ctl("stop", "-m", "immediate")
        except RuntimeError:
            pass  # already stopped
        shutil.rmtree(self.root, ignore_errors=True)
