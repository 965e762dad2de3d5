"""Opening the experience store from a command: the one place the CLI does so."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

STALE_ENV = "DELIBCTL_STALE_S"
RETRY_ENV = "DELIBCTL_RETRY_S"


def open_store(ctx: typer.Context, *, write: bool) -> ExperienceStore:
    """The store named by --db / DELIBCTL_DB; reading commands never create a database."""
    from delibctl.store import open_store as open_url, resolve_url

    db = (ctx.find_root().obj or {}).get("db")
    max_age = stale_after_s()  # a bad $DELIBCTL_STALE_S fails before anything is opened
    retry = retry_s()
    store = open_url(resolve_url(db), create=write)
    store.stale_after_s = max_age  # how old a heartbeat may be before its run is taken as dead
    store.retry_s = retry  # how long a lost connection or a busy database is retried (store/retry.py)
    # Closed when the command ends, whether or not it used ``with``: its connections go back and
    # SQLite checkpoints and removes its WAL file then, not whenever the engine is collected.
    ctx.call_on_close(store.close)
    return store


def command_line(ctx: typer.Context, *args: str) -> str:
    """``delibctl [--db DB] ARGS``: a command on the store this one uses, to paste in this shell."""
    import shlex

    db = (ctx.find_root().obj or {}).get("db")
    return shlex.join(["delibctl", *(("--db", db) if db else ()), *args])


def stale_after_s() -> float:
    """Seconds without a heartbeat after which a 'running' run is taken as dead ($DELIBCTL_STALE_S)."""
    from delibctl.store.sqlstore import STALE_AFTER_S

    return _seconds(STALE_ENV, STALE_AFTER_S)


def retry_s() -> float:
    """Seconds a store call retries a lost connection or a busy database ($DELIBCTL_RETRY_S; 0: off)."""
    from delibctl.store.retry import RETRY_S

    return _seconds(RETRY_ENV, RETRY_S)


def _seconds(env: str, default: float) -> float:
    raw = os.environ.get(env, "").strip()
    if not raw:
        return default
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{env}: expected a number of seconds, got {raw!r}") from None
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{env}: must be a finite number of seconds >= 0, got {raw!r}")
    return value


def mark_stale_runs(store: ExperienceStore) -> list[str]:
    """Mark runs whose process died (heartbeat older than the threshold) as interrupted.

    Best effort: a store that cannot be written now (read-only, or busy past the timeout) is
    shown as it is rather than not at all.
    """
    from delibctl.store.errors import StoreError

    max_age = stale_after_s()
    try:
        names = store.mark_stale_runs(max_age)
    except StoreError:
        return []
    return names
