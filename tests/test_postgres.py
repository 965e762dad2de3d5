"""The store on a real PostgreSQL server: schema, upgrade, the set lock, errors, fingerprints.

What both kinds of store must do alike is in the parametrised tests (test_store.py,
test_faults.py, over conftest.py's ``store_url`` and ``db_target``); these are what only a
server has: a schema built by the same revisions in PostgreSQL's DDL, an upgrade with no file
to back up, row locks that two processes really meet at, and connection failures. Skipped,
with a reason naming $DELIBCTL_TEST_POSTGRES, when no server is given.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from conftest import POSTGRES_ENV, postgres_server
from faultlib import Proc, at_revision, cli_env, rows, run_cli
from sqlalchemy import create_engine
from sqlalchemy.engine import make_url
from sqlalchemy.pool import NullPool
from support import cli, ok

from delibctl.config import DEFAULT
from delibctl.coordination.provenance import Provenance
from delibctl.store import Store, StoreError, head_revision, open_store
from delibctl.store.check import check_database
from delibctl.store.models import metadata

ONE_LEARNER = "error: profile set 'shared' is being learnt into by run "


def _ok(done: subprocess.CompletedProcess[str]) -> subprocess.CompletedProcess[str]:
    assert done.returncode == 0, done.stderr
    return done


def test_the_revisions_build_exactly_the_models_schema_on_postgresql(postgres_url: str) -> None:
    Store.open(postgres_url, create=True).close()
    engine = create_engine(postgres_url, poolclass=NullPool)
    with engine.connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True, "version_table": "delibctl_schema_version"})
        assert compare_metadata(ctx, metadata) == []
        assert conn.exec_driver_sql("SELECT version_num FROM delibctl_schema_version").scalar() == head_revision()
    engine.dispose()


def test_db_upgrade_on_postgresql_keeps_the_data_makes_no_file_backup_and_says_so(
    postgres_url: str, tmp_path: Path
) -> None:
    at_revision(postgres_url, "0003")  # type: ignore[arg-type]  # faultlib takes a URL too
    engine = create_engine(postgres_url, poolclass=NullPool)
    with engine.begin() as conn:
        conn.exec_driver_sql(
            "INSERT INTO runs (name, kind, selector, learn, config_json, seed, run_index, trials_planned, "
            "package_version, status, created_at, updated_at) VALUES ('old', 'evaluate', 'random', false, '{}', 9, "
            "0, 1, '0.0.1', 'completed', '2024-01-01 00:00:00', '2024-01-01 00:00:00')")
        conn.exec_driver_sql(
            "INSERT INTO trials (run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, "
            "cycles) VALUES (1, 0, 42, 'goal', 1.25, 1250, 0, 80.0, 0)")
    engine.dispose()
    refused = run_cli(postgres_url, "runs", "list", cwd=tmp_path)  # type: ignore[arg-type]
    assert refused.returncode == 2 and refused.stderr.strip().splitlines() == [
        f"error: database is at schema revision 0003, this delibctl needs {head_revision()}: run `delibctl db upgrade`"]
    shown = make_url(postgres_url).render_as_string(hide_password=True)
    done = _ok(run_cli(postgres_url, "db", "upgrade", cwd=tmp_path))  # type: ignore[arg-type]
    assert done.stdout.strip() == (
        f"upgraded {shown} from revision 0003 (no file backup of a server database: the upgrade ran as one "
        "transaction; back it up with the server's tools, e.g. pg_dump)")
    assert list(tmp_path.iterdir()) == []  # nothing written beside it
    with Store.open(postgres_url, create=False) as s:
        assert s.revision == head_revision()
        (row,) = s.trials_for_runs([s.get_run("old").id])
        assert (row.seed, row.outcome, row.touched, row.goal_bound, row.reachable) == (42, "goal", None, None, None)
    again = _ok(run_cli(postgres_url, "db", "upgrade", cwd=tmp_path))  # type: ignore[arg-type]
    assert again.stdout.strip() == f"{shown} is already at this version's schema"


def _backends_waiting_on_a_lock(url: str) -> int:
    return int(rows(url, "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() "
                         "AND wait_event_type = 'Lock'")[0][0])


@pytest.mark.parametrize("set_exists", [True, False], ids=["existing set", "new set"])
def test_a_second_learner_waits_at_the_set_lock_and_is_then_refused(postgres_url: str, set_exists: bool) -> None:
    """The check-then-create of a learning run is atomic on PostgreSQL: while another
    transaction holds the set (its advisory lock, and its row FOR UPDATE if it has one), a
    second create_run waits at that lock (seen in pg_stat_activity, not guessed by a sleep),
    and once the first commits it sees the first's run and is refused."""
    with Store.open(postgres_url, create=True) as first, Store.open(postgres_url, create=True) as second:
        if set_exists:
            first.ensure_profile_set("shared", Provenance(alpha=0.1), learning=True)
        args: dict[str, Any] = dict(kind="train", selector="random", process="binary", profile_set="shared",
                                    learn=True, config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=5)
        outcome: list[BaseException | int] = []
        with first._write() as s:  # the first learner's transaction, held open
            from delibctl.store.learners import lock_set

            lock_set(s, "shared")
            s.connection().exec_driver_sql(
                "INSERT INTO runs (name, kind, selector, process, profile_set, learn, config_json, seed, run_index, "
                "trials_planned, package_version, status, created_at, updated_at, heartbeat_at) VALUES ('a', "
                "'train', 'random', 'binary', 'shared', true, '{}', 1, 0, 5, 'x', 'running', "
                "timezone('UTC', now()), timezone('UTC', now()), timezone('UTC', now()))")

            def create() -> None:
                try:
                    outcome.append(second.create_run(name="b", **args))
                except BaseException as exc:  # noqa: BLE001 - handed to the test thread
                    outcome.append(exc)

            worker = threading.Thread(target=create)
            worker.start()
            deadline = time.monotonic() + 30
            while _backends_waiting_on_a_lock(postgres_url) == 0 and time.monotonic() < deadline:
                assert worker.is_alive(), outcome  # it must wait, not pass
                time.sleep(0.01)
            assert _backends_waiting_on_a_lock(postgres_url) == 1 and not outcome
        worker.join(30)
        (got,) = outcome
        assert isinstance(got, StoreError), got
        assert str(got).startswith("profile set 'shared' is being learnt into by run 'a'")
        assert [r.name for r in second.list_runs()] == ["a"]
        # Nothing made early: a new set gets its row when learnt profiles are first saved.
        assert [n for n, _, _ in second.profile_set_names()] == (["shared"] if set_exists else [])


def test_two_trains_into_the_same_new_set_at_once_one_is_refused(postgres_url: str) -> None:
    """Two machines start learning into one new set of one server at the same moment: exactly
    one holds it and the other is refused in the one-learner line (neither could finish first:
    both have far more trials than the test waits for)."""
    procs = [Proc(postgres_url, ["train", "--process", "binary", "--trials", "100000", "--profiles", "shared",
                                 "--name", name, "--workers", "1"]) for name in ("a", "b")]
    try:
        deadline = time.monotonic() + 120
        while all(p.alive() for p in procs) and time.monotonic() < deadline:
            procs[0].wait_saved(1, 0.05)
        refused = [p for p in procs if not p.alive()]
        assert len(refused) == 1, [p.stderr for p in procs]
        (loser,) = refused
        (winner,) = [p for p in procs if p is not loser]
        assert loser.wait() == 2
        lines = loser.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(ONE_LEARNER + f"'{winner.args[8]}'"), lines
        assert "wait for it, or learn into another set" in lines[0]
        assert winner.wait_saved(1, 120), winner.stderr
    finally:
        for p in procs:
            p.kill()
    names = [r[0] for r in rows(postgres_url, "SELECT name FROM runs")]
    assert names == [winner.args[8]]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "delibctl", *args], capture_output=True, text=True,
                          env=cli_env(), timeout=120, check=False)


def test_server_problems_are_one_line_errors_naming_them(postgres_url: str) -> None:
    server = make_url(postgres_server())
    with socket_free_port() as port:
        down = server.set(port=port, database="x").render_as_string(hide_password=False)
    cases = [
        (down, "cannot connect to the PostgreSQL server of "),
        (server.set(database="no_such_db_here").render_as_string(hide_password=False),
         "database 'no_such_db_here' does not exist on the PostgreSQL server of "),
        (server.set(username="nobody_here", password="pw").render_as_string(hide_password=False),
         "the PostgreSQL server of "),
    ]
    for url, start in cases:
        # The first command as its own process (the entry point's handling, as a user meets
        # it); the others through the same command line in this process (support.cli: the
        # same group and error handling, without a second's start-up each).
        for k, args in enumerate((["runs", "list"], ["train", "--trials", "1"], ["db", "check"], ["db", "upgrade"],
                                  ["db", "fingerprint"])):
            if k == 0:
                done = _cli("--db", url, *args)
                code, err = done.returncode, done.stderr
            else:
                result = cli(url, *args)
                code, err = result.exit_code, result.stderr
            lines = err.strip().splitlines()
            assert code != 0 and len(lines) == 1 and "Traceback" not in err, (args, err)
            assert lines[0].startswith("error: " + start), (args, lines)
            assert ":pw@" not in lines[0]  # a password is never printed
    assert "refused the user or password in the URL" in _cli("--db", cases[2][0], "runs", "list").stderr
    with pytest.raises(StoreError, match="^cannot connect to the PostgreSQL server of .*: is it running"):
        open_store(down, create=True)


class socket_free_port:
    """A loopback port nothing listens on (held bound, not listening, while in use)."""

    def __enter__(self) -> int:
        import socket

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        return int(self.sock.getsockname()[1])

    def __exit__(self, *_exc: object) -> None:
        self.sock.close()


def test_the_same_work_on_sqlite_and_postgresql_has_equal_fingerprints(postgres_url: str, tmp_path: Path) -> None:
    commands = [
        ["train", "--process", "all", "--trials", "3", "--profiles", "p", "--seed", "2"],
        ["evaluate", "--selector", "coordinated", "--profiles", "p", "--learn", "--runs", "2", "--trials", "2",
         "--seed", "3"],
        ["evaluate", "--selector", "random", "--runs", "1", "--trials", "3", "--seed", "4"],
    ]
    sqlite = tmp_path / "same.db"
    prints = []
    for db in (sqlite, postgres_url):
        for args in commands:
            _ok(run_cli(db, *args, "--workers", "2", "--json", cwd=tmp_path))
        prints.append(json.loads(_ok(run_cli(db, "db", "fingerprint", "--json", cwd=tmp_path)).stdout))
        report = check_database(str(db) if isinstance(db, str) else f"sqlite:///{db}")
        assert report.ok and report.checked_sets == ["p"], report.violations
    assert prints[0]["tables"]["samples"]["rows"] > 0
    assert prints[0] == prints[1]


def test_a_robustness_variant_reads_the_base_runs_on_postgresql_as_on_sqlite(postgres_url: str, tmp_path: Path) -> None:
    """A variant's reused runs are stored once and referenced (revision 0011) on a server too: the
    same references, the same fingerprint, `db check` clean, the base study completed again."""
    study = ["reproduce", "--quick", "--runs", "2", "--trials", "2", "--train-trials", "6", "--workers", "1", "--json"]
    variant = ["robustness", "--variant", "tolerance*2", "--runs", "1", "--workers", "1", "--json"]
    prints, tables, readers = [], [], []
    for db in (tmp_path / "same.db", postgres_url):
        ok(cli(db, *study))
        tables.append(json.loads(ok(cli(db, *variant)).stdout))
        prints.append(json.loads(ok(cli(db, "db", "fingerprint", "--json")).stdout))
        readers.append(rows(db, "SELECT r.name, s.name FROM runs r JOIN runs s ON s.id = r.source_run_id ORDER BY r.name"))
        assert rows(db, "SELECT status FROM studies WHERE name = 'quick-s1'") == [("completed",)]
        report = check_database(postgres_url if isinstance(db, str) else f"sqlite:///{db}")
        assert report.ok, report.violations
    assert readers[0] and readers[0] == readers[1]
    assert tables[0] == tables[1] and prints[0] == prints[1]


def test_without_a_server_the_postgresql_tests_skip_naming_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(POSTGRES_ENV, raising=False)
    with pytest.raises(pytest.skip.Exception, match=POSTGRES_ENV):
        postgres_server()
    with socket_free_port() as port:
        monkeypatch.setenv(POSTGRES_ENV, f"postgresql+psycopg://postgres@127.0.0.1:{port}/postgres")
        with pytest.raises(pytest.skip.Exception, match=f"the PostgreSQL server of {POSTGRES_ENV} is unreachable"):
            postgres_server()


def test_the_readmes_postgresql_commands_run_on_a_fresh_database(postgres_url: str, tmp_path: Path) -> None:
    """README, "A shared store (PostgreSQL)": its delibctl lines, in order, against a new database
    (the install, createdb and export lines are what the fixture did)."""
    import re
    import shlex

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = text.split("## A shared store (PostgreSQL)\n", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.DOTALL)
    assert block is not None
    lines = block.group(1).splitlines()
    assert any(line.startswith("export DELIBCTL_DB=postgresql+psycopg://") for line in lines)
    commands = [shlex.split(line) for line in lines if line.startswith("delibctl ")]
    assert [c[1] for c in commands] == ["reproduce", "db", "db"]
    for words in commands:
        _ok(subprocess.run([sys.executable, "-m", "delibctl", *words[1:]], capture_output=True, text=True,
                           env=cli_env(DELIBCTL_DB=postgres_url), cwd=tmp_path, timeout=600, check=False))
    from delibctl.experiments import study as st

    planned = sum(plan.trials for batch in st.batches("quick", st.quick(DEFAULT)) for plan in batch.plans)
    assert rows(postgres_url, "SELECT count(*) FROM trials")[0][0] == planned  # every trial reproduce --quick plans


def test_a_user_without_write_access_reads_and_is_refused_writes_in_one_line(postgres_url: str) -> None:
    import uuid

    _ok(run_cli(postgres_url, "train", "--process", "binary", "--trials", "1", "--workers", "1"))
    role = f"delibctl_reader_{uuid.uuid4().hex[:8]}"  # roles are the cluster's: a unique one, dropped after
    engine = create_engine(postgres_url, poolclass=NullPool, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.exec_driver_sql(f"CREATE ROLE {role} LOGIN")
        conn.exec_driver_sql(f"GRANT SELECT ON ALL TABLES IN SCHEMA public TO {role}")
    try:
        reader = make_url(postgres_url).set(username=role).render_as_string(hide_password=False)
        for args in (["db", "fingerprint"], ["db", "check"], ["profiles", "list"]):
            _ok(run_cli(reader, *args))
        refused = run_cli(reader, "train", "--process", "binary", "--trials", "1", "--profiles", "x", "--name", "new",
                          "--workers", "1")
        lines = refused.stderr.strip().splitlines()
        assert refused.returncode == 2 and len(lines) == 1 and "Traceback" not in refused.stderr
        assert "permission denied" in lines[0] and "grant the user access to delibctl's tables" in lines[0]
    finally:
        with engine.connect() as conn:
            conn.exec_driver_sql(f"DROP OWNED BY {role}")
            conn.exec_driver_sql(f"DROP ROLE {role}")
        engine.dispose()


def test_a_lock_held_longer_than_the_busy_timeout_is_a_clear_error(postgres_url: str) -> None:
    """As on SQLite, waiting for another writer is bounded by the busy timeout (lock_timeout)."""
    with Store.open(postgres_url, create=True) as holder, \
            Store.open(postgres_url, create=False, busy_timeout_ms=50) as waiter:
        holder.ensure_profile_set("shared", Provenance(alpha=0.1), learning=True)
        with holder._write() as s:
            from delibctl.store.learners import lock_set

            lock_set(s, "shared")
            with pytest.raises(StoreError) as exc:
                waiter.create_run(name="b", kind="train", selector="random", process="binary", profile_set="shared",
                                  learn=True, config={}, seed=1, run_index=0, trials_planned=1)
            assert str(exc.value) == "database is busy (another delibctl is writing); retry"
        assert waiter.list_runs() == []
        waiter.create_run(name="b", kind="train", selector="random", process="binary", profile_set="shared",
                          learn=True, config={}, seed=1, run_index=0, trials_planned=1)  # free again


def test_two_writers_storing_the_same_knowledge_at_once_store_it_once(postgres_url: str) -> None:
    """save_knowledge checks, then inserts: on PostgreSQL another process may insert the same
    knowledge in between (seen once in a clean-clone CI run as a unique-constraint error). Made
    deterministic: the second writer's check says "missing", and the first writer stores it
    right then; the second's insert is refused and dropped, and the knowledge is stored once."""
    import contextlib

    import sqlalchemy as sa

    from delibctl.deliberation.knowledge import Knowledge
    from delibctl.store.models import KnowledgeRow

    knowledge = Knowledge((), 1, 1, 7)
    with Store.open(postgres_url, create=True) as a, Store.open(postgres_url, create=False) as b:
        real = b._write

        @contextlib.contextmanager
        def racing():  # type: ignore[no-untyped-def]
            with real() as s:
                check = s.scalar
                calls = 0

                def first_check_misses(*args: Any, **kw: Any) -> Any:
                    nonlocal calls
                    calls += 1
                    if calls == 1:
                        a.save_knowledge(knowledge)  # the other writer, between check and insert
                        return None
                    return check(*args, **kw)

                s.scalar = first_check_misses  # type: ignore[method-assign]
                yield s

        b._write = racing  # type: ignore[method-assign]
        assert b.save_knowledge(knowledge) == knowledge.digest()
        with a._read() as s:
            assert s.scalar(sa.select(sa.func.count()).select_from(KnowledgeRow)) == 1


def test_bookkeeping_on_postgresql_keeps_db_check_passing(postgres_url: str) -> None:
    """Revision 0009's columns and the batches commands in PostgreSQL's SQL (issue 28)."""
    from support import cli, run_ok

    run_ok(postgres_url, "train", "--process", "binary", "--trials", "1", "--workers", "1", "--profiles", "p", "--json")
    run_ok(postgres_url, "batches", "tag", "train-binary-p-s1", "paper", "exp=1")
    run_ok(postgres_url, "batches", "note", "train-binary-p-s1", "on a server")
    run_ok(postgres_url, "batches", "rename", "train-binary-p-s1", "mine")
    listed = json.loads(run_ok(postgres_url, "studies", "list", "--json", "--tag", "exp=1").stdout)
    assert [(s["name"], s["status"], s["tags"], s["note"]) for s in listed] == [
        ("mine", "completed", ["exp=1", "paper"], "on a server")]
    assert json.loads(run_ok(postgres_url, "runs", "show", "mine", "--json").stdout)["provenance"]["host"]
    assert check_database(postgres_url).ok
    assert "pass --with-profiles" in cli(postgres_url, "batches", "delete", "mine", "--yes").output
    run_ok(postgres_url, "batches", "delete", "mine", "--yes", "--with-profiles")
    assert rows(postgres_url, "SELECT count(*) FROM runs") == [(0,)]  # type: ignore[arg-type]
    assert check_database(postgres_url).ok


@pytest.mark.parametrize("message", [
    "error ignored terminating %r: %s",  # a COPY's or a pipeline's end (psycopg/_copy.py, _pipeline.py)
    "error ignored exiting %r: %s",  # a pipeline whose sync found the server gone (_pipeline_base.py)
    "error ignored in rollback on %s: %s",  # a connection's block (connection.py)
    "error ignored in rollback of %s: %s",  # a transaction's (transaction.py)
])
def test_every_secondary_warning_psycopg_logs_while_an_error_leaves_is_dropped(message: str) -> None:
    """Which one psycopg logs depends on when it notices a lost server (the test below saw two):
    each is dropped, and a warning of anything else still reaches the user."""
    import logging

    import delibctl.store.engine  # noqa: F401  (installs the filter)

    log = logging.getLogger("psycopg")
    record = log.makeRecord("psycopg", logging.WARNING, __file__, 1, message, ("<Pipeline>", "server closed"), None)
    assert not all(f.filter(record) for f in log.filters)
    other = log.makeRecord("psycopg", logging.WARNING, __file__, 1, "connection %s is slow", ("x",), None)
    assert all(f.filter(other) for f in log.filters)


def test_psycopgs_warning_after_a_lost_pipeline_or_copy_never_reaches_stderr(postgres_url: str,
                                                                             caplog: pytest.LogCaptureFixture) -> None:
    """A connection lost inside an ``executemany`` (psycopg runs it in a pipeline) or a COPY:
    psycopg, ending the block while its error leaves, logs ``error ignored terminating ...``,
    which Python printed on stderr beside the store's one-line error (seen in CI: a `train` whose
    server stopped said four lines). The store's filter drops it; here the backend is ended from
    another connection while each block raises, so the warning is logged every time."""
    import logging

    import psycopg

    import delibctl.store.engine  # noqa: F401  (installs the filter, as opening any store does)

    conninfo = make_url(postgres_url).set(drivername="postgresql").render_as_string(hide_password=False)
    caplog.set_level(logging.WARNING, logger="psycopg")
    with psycopg.connect(conninfo, autocommit=True) as killer:
        for block in ("pipeline", "copy"):
            conn = psycopg.connect(conninfo)
            pid = conn.info.backend_pid
            with pytest.raises(RuntimeError):
                if block == "pipeline":
                    with conn.pipeline():
                        conn.execute("SELECT 1")
                        killer.execute("SELECT pg_terminate_backend(%s)", (pid,))
                        raise RuntimeError("the block's own error")
                else:
                    with conn.cursor().copy("COPY (SELECT 1) TO STDOUT"):
                        killer.execute("SELECT pg_terminate_backend(%s)", (pid,))
                        raise RuntimeError("the block's own error")
            conn.close()
    warned = [r.getMessage() for r in caplog.records if r.name == "psycopg" and r.levelno >= logging.WARNING]
    assert warned == []
