"""tests/shared_stores.py: a store several files start from is built once per run, whoever asks
first, and each asker gets a whole copy of its own."""

from __future__ import annotations

import multiprocessing
import sqlite3
from pathlib import Path

import pytest
from shared_stores import copy_built


def _build(db: Path) -> None:
    """A small store, and a line in builds.txt for each time it is built."""
    with (db.parent / "builds.txt").open("a") as log:
        log.write("built\n")
    with sqlite3.connect(db) as con:
        con.execute("PRAGMA journal_mode=WAL")
        con.execute("CREATE TABLE t (x INTEGER)")
        con.executemany("INSERT INTO t VALUES (?)", [(i,) for i in range(1000)])
    con.close()


def _ask(folder: str, into: str, start: object) -> None:
    start.wait()  # type: ignore[attr-defined]  # every asker at once
    copy_built(Path(folder), _build, Path(into))


def test_processes_asking_at_once_build_once_and_each_copy_is_whole(tmp_path: Path) -> None:
    folder = tmp_path / "shared"
    fork = multiprocessing.get_context("fork")
    start = fork.Barrier(4)
    askers = [fork.Process(target=_ask, args=(str(folder), str(tmp_path / f"copy{i}.db"), start)) for i in range(4)]
    for p in askers:
        p.start()
    for p in askers:
        p.join(60)
    assert [p.exitcode for p in askers] == [0, 0, 0, 0]
    assert (folder / "builds.txt").read_text() == "built\n"
    for i in range(4):
        with sqlite3.connect(tmp_path / f"copy{i}.db") as con:
            assert con.execute("SELECT count(*), sum(x) FROM t").fetchone() == (1000, 999 * 1000 // 2)
        con.close()


def test_a_build_that_failed_is_done_again_by_the_next_asker(tmp_path: Path) -> None:
    folder = tmp_path / "shared"

    def half(db: Path) -> None:
        db.write_bytes(b"half a store")
        raise RuntimeError("the build failed")

    with pytest.raises(RuntimeError, match="the build failed"):
        copy_built(folder, half, tmp_path / "a.db")
    assert not (tmp_path / "a.db").exists()
    copy_built(folder, _build, tmp_path / "b.db")
    with sqlite3.connect(tmp_path / "b.db") as con:
        assert con.execute("SELECT count(*) FROM t").fetchone() == (1000,)
    con.close()

