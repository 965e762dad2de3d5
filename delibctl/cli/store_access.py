"""Opening the experience store from a command: the one place the CLI does so."""

from __future__ import annotations

from typing import Any

import typer


def open_store(ctx: typer.Context, *, write: bool) -> Any:
    """The store named by --db / DELIBCTL_DB; reading commands never create a database."""
    from delibctl.store.storage import Store, resolve_url

    db = (ctx.find_root().obj or {}).get("db")
    return Store.open(resolve_url(db), create=write)
