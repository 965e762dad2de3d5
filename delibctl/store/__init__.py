"""Persistence: the only package that talks to the database (SQLAlchemy + alembic)."""

from delibctl.store.storage import RunInfo, Store, StoreError, TrialRow, head_revision, resolve_url, upgrade

__all__ = ["RunInfo", "Store", "StoreError", "TrialRow", "head_revision", "resolve_url", "upgrade"]
