"""StoreError, and the one translation of a DBAPI error into it (every database problem leaves
the store as one line a user can act on)."""

from __future__ import annotations

import re

from sqlalchemy import exc as sa_exc


class StoreError(Exception):
    """A database problem, said in one line a user can act on.

    ``commit_unknown``: raised by a write's COMMIT itself, whose answer never came (a lost
    connection): the write may or may not be stored (store/retry.py resolves which)."""

    commit_unknown = False

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))


class StoreBusy(StoreError):
    """Another connection holds the lock for longer than the busy timeout (or SQLite refused
    at once, without its busy handler: it does so around a new file's switch to WAL).
    Transient: a long command retries it (store/retry.py)."""


class StoreLost(StoreError):
    """The server cannot be reached, or the connection to it was lost (a restart, a failover,
    a network blip). Transient: a long command retries it once it has connected (store/retry.py)."""


# PostgreSQL's SQLSTATEs (its errcodes appendix) that a user can act on, by what they mean.
_PG_BUSY = ("40001", "40P01", "55P03")  # serialization failure, deadlock, lock not available
_PG_AUTH = ("28000", "28P01")  # invalid authorization, invalid password
_PG_NO_DATABASE = "3D000"
_PG_LOST = ("57P01", "57P02", "57P03", "08000", "08003", "08006")  # shut down, connection lost


def _server(where: str) -> str:
    return f"the PostgreSQL server of {where}"


def _translate_postgres(orig: BaseException, where: str) -> StoreError | None:
    """A psycopg error in one line, or None for one said the common way below.

    Connection failures carry no SQLSTATE (libpq refuses before the server answers), so they
    are told apart by libpq's own words."""
    state = str(getattr(orig, "sqlstate", "") or "")
    text = " ".join(str(orig).split())
    low = text.lower()
    if state in _PG_BUSY:
        return StoreBusy("database is busy (another delibctl is writing); retry")
    named = re.search(r'database "([^"]+)" does not exist', text)
    if state == _PG_NO_DATABASE or named:
        db = named.group(1) if named else "NAME"
        return StoreError(f"database {db!r} does not exist on {_server(where)}: create it first "
                          f"(createdb {db}, or CREATE DATABASE)")
    if (state in _PG_AUTH or "authentication failed" in low or "no password supplied" in low
            or re.search(r'role "[^"]*" does not exist', text)):
        return StoreError(f"{_server(where)} refused the user or password in the URL ({_after_failed(text)})")
    if "connection refused" in low or "could not connect" in low or "timeout expired" in low:
        return StoreLost(f"cannot connect to {_server(where)}: is it running, on that host and port? ({_after_failed(text)})")
    if "could not translate host name" in low or "name or service not known" in low:
        return StoreLost(f"cannot connect to {_server(where)}: unknown host ({_after_failed(text)})")
    if low.startswith("connection failed"):  # libpq's words for any other failure to connect
        return StoreLost(f"cannot connect to {_server(where)} ({_after_failed(text)})")
    if state in _PG_LOST or "server closed the connection" in low or "consuming input failed" in low:
        return StoreLost(f"lost the connection to {_server(where)} ({_after_failed(text)}); what was committed is kept: resume")
    if state == "42501":
        return StoreError(f"{where}: permission denied ({text}): grant the user access to delibctl's tables "
                          "(docs/scale-out.md, PostgreSQL)")
    if state == "53100":
        return StoreError(f"cannot write to {where}: the server's disk is full")
    if state == "22003":  # numeric_value_out_of_range: e.g. a count beyond a 32-bit INTEGER column
        return StoreError(f"refusing to store a number too large for its column ({text})")
    if state == "23505":
        return StoreError(f"refusing to store a duplicate ({text})")
    if state == "23502":
        return StoreError(f"cannot store a missing or NaN value ({text})")
    return None


def _after_failed(text: str) -> str:
    """libpq's reason without its 'connection to server at ..., port N failed:' preamble."""
    return text.rsplit(" failed: ", 1)[-1].removeprefix("FATAL: ").strip()


def translate_error(exc: sa_exc.DBAPIError, where: str) -> StoreError:
    orig = exc.orig
    if orig is not None and type(orig).__module__.split(".")[0] == "psycopg":
        said = _translate_postgres(orig, where)
        if said is not None:
            return said
    name = str(getattr(orig, "sqlite_errorname", ""))
    text = str(orig).splitlines()[0] if str(orig) else orig.__class__.__name__
    if name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")) or "database is locked" in text:
        return StoreBusy("database is busy (another delibctl is writing); retry")
    if name.startswith("SQLITE_READONLY"):
        return StoreError(
            f"{where} is read-only: cannot write to it (check the permissions of the file and its folder)"
        )
    if name in ("SQLITE_NOTADB", "SQLITE_CORRUPT") or "not a database" in text or "malformed" in text:
        return StoreError(f"{where} is not a delibctl database ({text})")
    if name.startswith("SQLITE_CANTOPEN"):
        return StoreError(f"cannot open the database {where} ({text})")
    if name == "SQLITE_FULL":
        return StoreError(f"cannot write to {where}: the disk is full")
    if name.startswith(("SQLITE_CONSTRAINT_UNIQUE", "SQLITE_CONSTRAINT_PRIMARYKEY")):
        return StoreError(f"refusing to store a duplicate ({text})")
    if name.startswith("SQLITE_CONSTRAINT_NOTNULL"):
        return StoreError(f"cannot store a missing or NaN value ({text})")
    return StoreError(f"database error on {where}: {text}")
