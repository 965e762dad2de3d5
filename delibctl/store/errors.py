"""StoreError, and the one translation of a DBAPI error into it (every database problem leaves
the store as one line a user can act on)."""

from __future__ import annotations

from sqlalchemy import exc as sa_exc


class StoreError(Exception):
    """A database problem, said in one line a user can act on."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))


class StoreBusy(StoreError):
    """Another connection holds the lock for longer than the busy timeout (or SQLite refused
    at once, without its busy handler: it does so around a new file's switch to WAL)."""



def _translate(exc: sa_exc.DBAPIError, where: str) -> StoreError:
    orig = exc.orig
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
