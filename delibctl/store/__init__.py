"""Persistence: the only package that talks to the database (SQLAlchemy + alembic).

Callers type against :class:`~delibctl.store.interface.ExperienceStore` and open a store with
:func:`open_store`, which picks the implementation by the URL's scheme (like MLflow's store
registry): one table below, written once.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

from delibctl.store.engine import BUSY_TIMEOUT_MS, resolve_url
from delibctl.store.errors import StoreError
from delibctl.store.records import RunInfo, StudyInfo, TrialRow
from delibctl.store.sqlstore import Store
from delibctl.store.versions import head_revision, upgrade

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# Database backend (the URL scheme before any ``+driver``) -> "module:class" of its store.
IMPLEMENTATIONS = {
    "sqlite": "delibctl.store.sqlstore:Store",
    "postgresql": "delibctl.store.sqlstore:Store",  # postgresql+psycopg
}
SCHEMES = ("sqlite", "postgresql+psycopg")  # what the message for an unknown one names


def open_store(url: str, *, create: bool, busy_timeout_ms: int = BUSY_TIMEOUT_MS,
               read_only: bool = False) -> ExperienceStore:
    """The store at ``url`` (a SQLAlchemy URL; see :func:`resolve_url` for paths), opened by the
    implementation its scheme names. ``create``: a missing SQLite file is made at schema head.
    StoreError: an unknown scheme (in one line naming the ones supported), or any reason
    :meth:`Store.open` gives. ``read_only``: connections that refuse every write (``delibctl ui``)."""
    from sqlalchemy import exc as sa_exc
    from sqlalchemy.engine import make_url

    try:
        u = make_url(url)
    except sa_exc.ArgumentError:
        raise StoreError(f"not a database URL or file path: {url!r}") from None
    target = IMPLEMENTATIONS.get(u.get_backend_name())
    if target is None:
        raise StoreError(
            f"unknown kind of database {u.drivername!r} in {u.render_as_string(hide_password=True)} "
            f"(delibctl stores in: {', '.join(SCHEMES)})"
        )
    module, _, name = target.partition(":")
    implementation = getattr(import_module(module), name)
    opened = {"read_only": True} if read_only else {}  # asked only then: a store that cannot be read-only fails rather than write
    store: ExperienceStore = implementation.open(url, create=create, busy_timeout_ms=busy_timeout_ms, **opened)
    return store


__all__ = [
    "IMPLEMENTATIONS",
    "RunInfo",
    "Store",
    "StoreError",
    "StudyInfo",
    "TrialRow",
    "head_revision",
    "open_store",
    "resolve_url",
    "upgrade",
]
