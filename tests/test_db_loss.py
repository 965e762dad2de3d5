"""Transient database loss is survived (issue 30): a lost connection or a busy database during a
long command is retried, with growing waits, for $DELIBCTL_RETRY_S; no trial is lost or stored
twice; the one-learner rule holds across the reconnect; past the retry time, one line.

In-process checks on SQLite first (a lock held by another connection past the busy timeout is
the loss; the retry's wait is where the test does what happens meanwhile, deterministically),
then real PostgreSQL servers of the tests' own, restarted and stopped under a running command
(tests/pgserver.py)."""

from __future__ import annotations

import re
import sqlite3
import time
from collections.abc import Callable, Iterator
from itertools import islice
from pathlib import Path

import cliserver
import pgserver
import pytest
from faultlib import Proc, cli_env, command, rows
from sqlalchemy import event
from sqlalchemy import exc as sa_exc
from sqlalchemy.orm import Session
from support import run_ok

from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.store.errors import StoreBusy, StoreError
from delibctl.store.retry import waits
from delibctl.store.sqlstore import Store
from delibctl.trial import TrialResult

RETRIED = re.compile(r"^retried (\w+) after (\d+) losses in ([\d.]+) s$")


def _trial(k: int) -> TrialResult:
    from test_store_bulk import edge_trial  # one trial's worth of rows, as the bulk tests store them

    return edge_trial(k, 3)


def _url(db: Path) -> str:
    return f"sqlite:///{db}"


def _learning_run(store: Store, name: str, profile_set: str = "p") -> int:
    return store.create_run(name=name, kind="train", selector="fixed", process="binary", profile_set=profile_set,
                            learn=True, config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=10)


class Lock:
    """Another connection's write lock on a SQLite file (BEGIN IMMEDIATE), held until released."""

    def __init__(self, db: Path) -> None:
        self.conn = sqlite3.connect(db, isolation_level=None)
        self.conn.execute("BEGIN IMMEDIATE")

    def release(self) -> None:
        self.conn.execute("ROLLBACK")
        self.conn.close()


@pytest.fixture
def busy(tmp_path: Path) -> Iterator[tuple[Store, Path]]:
    """A store whose busy timeout is 50 ms and whose calls retry for 30 s."""
    db = tmp_path / "s.db"
    store = Store.open(_url(db), create=True, busy_timeout_ms=50)
    store.retry_s = 30
    yield store, db
    store.close()


def test_waits_grow_from_a_quarter_second_doubling_to_five_seconds() -> None:
    assert list(islice(waits(), 8)) == [0.25, 0.5, 1.0, 2.0, 4.0, 5.0, 5.0, 5.0]


def _during_the_wait(store: Store, *acts: Callable[[], None]) -> list[float]:
    """The store's waits, each doing the next of ``acts`` (what happens while it waits)."""
    spent: list[float] = []
    todo = list(acts)

    def sleep(seconds: float) -> None:
        spent.append(seconds)
        if todo:
            todo.pop(0)()

    store.retry.sleep = sleep
    return spent


def test_a_lock_held_past_the_busy_timeout_is_waited_out(busy: tuple[Store, Path]) -> None:
    store, db = busy
    run = _learning_run(store, "r")
    lock = Lock(db)
    spent = _during_the_wait(store, lambda: None, lock.release)  # busy twice, then free
    store.save_trials(run, [(0, _trial(0))], "p", ProfileTable({(0, "binary", 50.0): ProcessProfile(1.0, 1)}), 0.1)
    assert spent == [0.25, 0.5]
    assert store.done_trial_indices(run) == {0}
    assert store.load_profiles("p") == ProfileTable({(0, "binary", 50.0): ProcessProfile(1.0, 1)})


def test_without_retrying_a_busy_database_is_said_at_once(busy: tuple[Store, Path]) -> None:
    store, db = busy
    store.retry_s = 0
    lock = Lock(db)
    try:
        with pytest.raises(StoreBusy, match=r"^database is busy \(another delibctl is writing\); retry$"):
            _learning_run(store, "r")
    finally:
        lock.release()


def test_past_the_retry_time_one_line_and_no_more_retrying(busy: tuple[Store, Path]) -> None:
    store, db = busy
    store.retry_s = 0.6
    lock = Lock(db)
    try:
        t0 = time.monotonic()
        with pytest.raises(StoreBusy) as exc:
            _learning_run(store, "r")
        took = time.monotonic() - t0
        assert str(exc.value) == ("database is busy (another delibctl is writing); retry "
                                  "(retried for 0.6 s: $DELIBCTL_RETRY_S)")
        assert 0.6 <= took < 5, took
        t0 = time.monotonic()
        with pytest.raises(StoreBusy, match=r"retry$"):  # gave up once: the error path is not held up
            store.heartbeat(1)
        assert time.monotonic() - t0 < 0.6
    finally:
        lock.release()
    assert store.list_runs() == []


class UnansweredCommit:
    """The next ``times`` COMMITs of write transactions are done, and then their answer is lost
    (raised as the driver would: a lock error, i.e. transient), as when a connection drops
    after the server committed."""

    def __init__(self, times: int = 1) -> None:
        self.left = times

    def __call__(self, session: Session) -> None:
        if self.left > 0:
            self.left -= 1
            raise sa_exc.OperationalError("COMMIT", None, sqlite3.OperationalError("database is locked"))


@pytest.fixture
def unanswered() -> Iterator[UnansweredCommit]:
    hook = UnansweredCommit()
    event.listen(Session, "after_commit", hook)
    yield hook
    event.remove(Session, "after_commit", hook)


def test_an_unanswered_commit_is_resolved_by_what_is_stored(busy: tuple[Store, Path],
                                                            unanswered: UnansweredCommit) -> None:
    """Redoing save_trials would refuse the trials as already stored; it must find them stored,
    once. The same for a run, a study and a snapshot: each stored once, its id returned."""
    store, db = busy
    _during_the_wait(store)
    study = store.create_study(name="b", config={}, seed=1)
    assert unanswered.left == 0
    unanswered.left = 1
    run = store.create_run(name="r", kind="train", selector="fixed", process="binary", profile_set="p", learn=True,
                           config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=10, study="b")
    unanswered.left = 1
    store.save_trials(run, [(0, _trial(0)), (1, _trial(1))], "p", ProfileTable({(0, "binary", 50.0): ProcessProfile(1.0, 1)}), 0.1)
    unanswered.left = 1
    snap = store.snapshot_profiles("p", "r@2", run, 2, store.load_profiles("p"))
    assert rows(db, "SELECT id, name FROM studies") == [(study, "b")]
    assert rows(db, "SELECT id, name FROM runs") == [(run, "r")]
    assert rows(db, "SELECT trial_index FROM trials ORDER BY trial_index") == [(0,), (1,)]
    assert rows(db, "SELECT count(*) FROM samples") == [(sum(len(_trial(k).samples) for k in (0, 1)),)]
    assert rows(db, "SELECT id FROM profile_snapshots WHERE label = 'r@2'") == [(snap,)]
    assert store.retry.losses == 4


def test_an_unanswered_commit_of_a_write_that_cannot_tell_is_not_redone(busy: tuple[Store, Path],
                                                                        unanswered: UnansweredCommit) -> None:
    """A rename redone after its commit would say 'no study named ...': such a write is said as
    it was, not retried (it may be stored: the user looks)."""
    store, _ = busy
    unanswered.left = 0
    store.create_study(name="b", config={}, seed=1)
    unanswered.left = 1
    with pytest.raises(StoreBusy):
        store.rename_study("b", "c")
    assert store.find_study("c") is not None and store.retry.losses == 0


def test_a_second_learner_let_in_during_the_outage_stops_the_first(busy: tuple[Store, Path]) -> None:
    """The outage outlasts the staleness window: another learner is admitted into the set while
    this run cannot write. On reconnecting, the run's first write checks for it (under the set's
    lock, as create_run checks) and stops, writing nothing: one learner."""
    store, db = busy
    run = _learning_run(store, "first")
    lock = Lock(db)
    other = Store.open(_url(db), create=False)
    other.stale_after_s = 0.0  # 'first' is stale to it: the outage has outlasted the window

    def meanwhile() -> None:
        lock.release()
        _learning_run(other, "second")

    _during_the_wait(store, meanwhile)
    try:
        with pytest.raises(StoreError, match=r"^run \d+ stops: while the database could not be reached, run "
                                             r"'second' started learning into profile set 'p'"):
            store.save_trials(run, [(0, _trial(0))], "p", ProfileTable(), 0.1)
    finally:
        other.close()
    assert store.done_trial_indices(run) == set()


def test_a_reset_during_the_outage_stops_the_run_rather_than_be_undone(busy: tuple[Store, Path]) -> None:
    store, db = busy
    run = _learning_run(store, "first")
    store.save_trials(run, [(0, _trial(0))], "p", ProfileTable({(0, "binary", 50.0): ProcessProfile(1.0, 1)}), 0.1)
    lock = Lock(db)
    other = Store.open(_url(db), create=False)
    other.stale_after_s = 0.0

    def meanwhile() -> None:
        lock.release()
        time.sleep(0.01)  # the reset's timestamp after the run's last heartbeat, on any clock's resolution
        other.reset_profiles("p")

    _during_the_wait(store, meanwhile)
    try:
        with pytest.raises(StoreError, match=r"^run \d+ stops: while the database could not be reached, profile set "
                                             r"'p' was reset"):
            store.save_trials(run, [(1, _trial(1))], "p", ProfileTable({(0, "binary", 50.0): ProcessProfile(2.0, 2)}), 0.1)
    finally:
        other.close()
    assert store.done_trial_indices(run) == {0} and store.load_profiles("p") == ProfileTable()


def test_with_no_other_learner_the_reconnected_run_goes_on(busy: tuple[Store, Path]) -> None:
    store, db = busy
    run = _learning_run(store, "first")
    before = store.get_run(run).heartbeat_at
    lock = Lock(db)
    _during_the_wait(store, lock.release)
    store.save_trials(run, [(0, _trial(0))], "p", ProfileTable(), 0.1)
    assert store.done_trial_indices(run) == {0} and not store.retry.reconnected
    after = store.get_run(run).heartbeat_at
    assert before is not None and after is not None and after >= before


def test_the_first_connection_is_not_retried() -> None:
    """A wrong port is one line at once, whatever the retry time."""
    from test_postgres import socket_free_port

    with socket_free_port() as port:
        url = f"postgresql+psycopg://u@127.0.0.1:{port}/x"
        t0 = time.monotonic()
        done = cliserver.run(command(url, "runs", "list"), timeout=60, env=cli_env(DELIBCTL_RETRY_S="60"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("error: cannot connect to the PostgreSQL server of ")
    assert time.monotonic() - t0 < 15


# --------------------------------------------------------------------------- real servers

TRAIN = ("train", "--process", "binary", "--trials", "20", "--workers", "1", "--json", "--name", "t")


@pytest.fixture(scope="module")
def server() -> Iterator[pgserver.Server]:
    why = pgserver.why_not()
    if why is not None:
        pytest.skip(why)
    made = pgserver.Server()
    yield made
    made.remove()


def _fingerprint(db: str | Path) -> str:
    return run_ok(db, "db", "fingerprint").output  # in this process: what `db fingerprint` prints


@pytest.fixture(scope="module")
def reference(server: pgserver.Server) -> str:
    """The fingerprint of TRAIN run uninterrupted."""
    url = server.create_database("reference")
    run_ok(url, *TRAIN)
    return _fingerprint(url)


def _retried(proc: Proc) -> list[tuple[str, int, float]]:
    return [(m.group(1), int(m.group(2)), float(m.group(3))) for m in map(RETRIED.match, proc.err_lines) if m]


def test_train_survives_a_server_restart(server: pgserver.Server, reference: str) -> None:
    url = server.create_database("restarted")
    proc = Proc(url, TRAIN, env=cli_env(DELIBCTL_REPORT_RETRIED="1"))
    try:
        assert proc.wait_saved(3, 120), proc.stderr
        t0 = time.monotonic()
        server.restart()
        restart_s = time.monotonic() - t0
        assert proc.alive() and len(proc.saved) < 20, "the run ended before the restart"
        assert proc.wait() == 0, proc.stderr
    finally:
        proc.kill()
    retried = _retried(proc)
    assert retried, f"the restart ({restart_s:.2f} s) was never met: {proc.stderr}"
    assert [ln for ln in proc.err_lines if not RETRIED.match(ln)] == [], proc.stderr
    assert sorted(i for _, i in proc.saved) == list(range(20))  # each trial saved once
    assert _fingerprint(url) == reference
    print(f"restart took {restart_s:.2f} s; retried: {retried}")


def test_a_server_down_past_the_retry_time_is_one_line_and_resume_finishes(server: pgserver.Server,
                                                                         reference: str) -> None:
    url = server.create_database("down")
    proc = Proc(url, TRAIN, env=cli_env(DELIBCTL_RETRY_S="2"))
    try:
        assert proc.wait_saved(3, 120), proc.stderr
        server.stop()
        t0 = time.monotonic()
        try:
            code = proc.wait(120)
        finally:
            server.start()
        took = time.monotonic() - t0
    finally:
        proc.kill()
    lines = proc.err_lines
    assert code != 0 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("error: ") and "(retried for 2 s: $DELIBCTL_RETRY_S)" in lines[0], lines
    assert 2 <= took < 30, took
    run_ok(url, *TRAIN[:-2], "--resume", "t")
    assert _fingerprint(url) == reference
    print(f"gave up {took:.2f} s after the stop: {lines[0]}")


@pytest.mark.slow
def test_reproduce_quick_survives_a_server_restart(server: pgserver.Server) -> None:
    known = "49126000e8529c6c"
    url = server.create_database("reproduce")
    proc = Proc(url, ("reproduce", "--quick", "--json"), env=cli_env(DELIBCTL_REPORT_RETRIED="1"))
    try:
        assert proc.wait_saved(60, 600), proc.stderr
        server.restart()
        assert proc.alive(), "reproduce ended before the restart"
        assert proc.wait(1200) == 0, proc.stderr
    finally:
        proc.kill()
    assert _retried(proc), proc.stderr
    assert known in _fingerprint(url).splitlines()[-1]
    print(f"reproduce --quick retried: {_retried(proc)}")


@pytest.mark.slow
def test_train_waits_out_a_sqlite_lock_held_past_the_busy_timeout(tmp_path: Path) -> None:
    """The busy timeout is 10 s: the lock is held 12 s (past it), within the retry time (60 s)."""
    db = tmp_path / "s.db"
    ref = tmp_path / "ref.db"
    run_ok(ref, *TRAIN)
    proc = Proc(db, TRAIN, env=cli_env(DELIBCTL_REPORT_RETRIED="1"))
    try:
        assert proc.wait_saved(3, 120), proc.stderr
        lock = Lock(db)
        try:
            time.sleep(12)  # a holder's time, not a race: the assertions below say whether it was met
            assert proc.alive()
        finally:
            lock.release()
        assert proc.wait() == 0, proc.stderr
    finally:
        proc.kill()
    assert _retried(proc), proc.stderr
    assert _fingerprint(db) == _fingerprint(ref)
