"""Stores to test against: a SQLite file, and a fresh database on a real PostgreSQL server.

The server is the one ``$DELIBCTL_TEST_POSTGRES`` names (a SQLAlchemy URL of a database the
user may run CREATE DATABASE from; ``.ci/run`` starts one and sets it). Each test gets a
database of its own, created under a unique name and dropped afterwards, so tests never see
each other's rows. Without the variable, or with the server unreachable, the PostgreSQL cases
are skipped with a reason that names the variable: never passed silently.

The suite runs in parallel (pytest-xdist, pyproject's addopts): a test's files go in its own
tmp_path (or tmp_path_factory for a module's store), a server it starts listens on port 0, a
PostgreSQL database is the fixtures' own (unique names), and the working folder and ``DELIBCTL_``
variables are as the test found them when it ends (``nothing_left_behind`` checks).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
import support

support.build_commands_once()

POSTGRES_ENV = "DELIBCTL_TEST_POSTGRES"
BACKENDS = ("sqlite", "postgres")
_reachable: dict[str, str | None] = {}  # server URL -> None if reachable, else why not


def _admin_engine(url: str) -> Any:
    from sqlalchemy import create_engine

    # AUTOCOMMIT: CREATE and DROP DATABASE cannot run inside a transaction block.
    return create_engine(url, isolation_level="AUTOCOMMIT", pool_pre_ping=True)


def postgres_server() -> str:
    """The server URL from the environment; pytest.skip (naming the variable) if there is none."""
    url = os.environ.get(POSTGRES_ENV, "").strip()
    if not url:
        pytest.skip(f"no PostgreSQL server: set {POSTGRES_ENV}=postgresql+psycopg://USER@HOST:PORT/DB "
                    "(.ci/run starts one)")
    if url not in _reachable:
        try:
            engine = _admin_engine(url)
            with engine.connect() as conn:
                conn.exec_driver_sql("SELECT 1")
            engine.dispose()
            _reachable[url] = None
        except Exception as exc:  # noqa: BLE001 - any reason at all is a reason to skip
            _reachable[url] = " ".join(str(exc).split())[:300]
    why = _reachable[url]
    if why is not None:
        pytest.skip(f"the PostgreSQL server of {POSTGRES_ENV} is unreachable: {why}")
    return url


def new_postgres_database() -> tuple[str, Any]:
    """(URL of a new empty database, a function dropping it)."""
    from sqlalchemy.engine import make_url

    server = postgres_server()
    name = f"delibctl_test_{uuid.uuid4().hex[:16]}"
    admin = _admin_engine(server)
    with admin.connect() as conn:
        conn.exec_driver_sql(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        with admin.connect() as conn:
            # FORCE (PostgreSQL 13+): a killed test process may have left a connection behind.
            conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.dispose()

    return make_url(server).set(database=name).render_as_string(hide_password=False), drop


def _ours(environ: Mapping[str, str]) -> dict[str, str]:
    return {k: v for k, v in environ.items() if k.startswith("DELIBCTL_")}


@pytest.fixture(autouse=True)
def nothing_left_behind() -> Iterator[None]:
    """The suite runs in parallel (pytest-xdist) and each worker runs many files one after
    another in one process: a test that leaves the working folder or a ``DELIBCTL_`` variable
    changed (use monkeypatch.chdir / setenv, or CliRunner's env=) errors here, before it can
    change what a later test sees."""
    cwd, env = os.getcwd(), _ours(os.environ)
    yield
    assert os.getcwd() == cwd, f"the test left the working folder at {os.getcwd()} (was {cwd})"
    left = _ours(os.environ)
    assert left == env, f"the test left DELIBCTL_ variables changed: {left} (was {env})"


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A fresh, empty PostgreSQL database for this test (skipped without a server)."""
    url, drop = new_postgres_database()
    try:
        yield url
    finally:
        drop()


@pytest.fixture(params=BACKENDS)
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A URL with no store behind it yet: a SQLite file, or a fresh PostgreSQL database."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'd.db'}"
        return
    url, drop = new_postgres_database()
    try:
        yield url
    finally:
        drop()


@pytest.fixture(params=BACKENDS)
def db_target(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Path | str]:
    """Where a delibctl command's ``--db`` points, on each kind of store: a SQLite file (a Path
    not created yet) or a fresh PostgreSQL database (its URL). tests/faultlib.py reads either."""
    if request.param == "sqlite":
        yield tmp_path / "store.db"
        return
    url, drop = new_postgres_database()
    try:
        yield url
    finally:
        drop()


@pytest.fixture(scope="module")
def csp() -> Any:
    """The CSP-Minizinc-Time-2016 scenario, read once per module (its tests only read it)."""
    from support import CSP_SCENARIO

    from delibctl.aslib.scenario import read_scenario  # the aslib extra: only where a test asks

    return read_scenario(CSP_SCENARIO)
