"""Stores that several test files build with the same command, built once per test run.

Why: a study is a function of its command (the same command on a fresh store gives the same
``db fingerprint``: tests/test_reproduce_report.py and test_faults check that), so files that
start from the same study need not each simulate it. The first test process (pytest-xdist
worker) to ask builds it, under a lock in the folder all of the run's workers share; every
caller then gets its own copy, so no file sees what another wrote into its store.

A key names a build; the same key must always mean the same command (``KEYS``).
"""

from __future__ import annotations

import fcntl
import gc
import os
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest
from faultlib import copy_db
from support import TINY_STUDY, run_ok


def _quick(db: Path) -> None:
    run_ok(db, "reproduce", "--quick", "--workers", "1", "--json")


def _tiny(db: Path) -> None:
    config = db.with_name("tiny.toml")
    config.write_text(TINY_STUDY, encoding="utf-8")
    run_ok(db, "reproduce", "--config", str(config), "--name", "tiny", "--workers", "1")


# key -> how its store is made (into a path that does not exist yet).
KEYS: dict[str, Callable[[Path], None]] = {
    "quick": _quick,  # `reproduce --quick` at the default seed: study quick-s1
    "tiny": _tiny,  # support.TINY_STUDY reproduced as study `tiny`
}


def _run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder every process of this test run shares: under pytest-xdist each worker's
    temporary root is a subfolder of it (pytest's ``popen-gwN``); without xdist, the root."""
    root = tmp_path_factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


def shared_store(tmp_path_factory: pytest.TempPathFactory, key: str, into: Path) -> Path:
    """A copy at ``into`` of the store ``KEYS[key]`` makes, built by the first process to ask."""
    return copy_built(_run_folder(tmp_path_factory) / "shared-stores" / key, KEYS[key], into)


def copy_built(folder: Path, build: Callable[[Path], None], into: Path) -> Path:
    """A copy at ``into`` of the store ``build`` makes in ``folder``, once for all the processes
    that ask with this folder: the first builds it, the others wait for it."""
    folder.mkdir(parents=True, exist_ok=True)
    built = folder / "store.db"
    with (folder / "lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # the others wait for the first build; released on close
        done = folder / "built"
        if not done.exists():
            for stale in folder.glob("store.db*"):  # a build that failed part-way
                stale.unlink()
            build(built)
            # The command ran in this process: a store it left to the garbage collector would
            # checkpoint its WAL into the file whenever collected, perhaps while another worker
            # copies it. Collect now and checkpoint, so the file is whole and never changes.
            gc.collect()
            with sqlite3.connect(built) as con:
                con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            con.close()
            done.touch()
        copy_db(built, into)
    return into
