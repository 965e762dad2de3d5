"""The source of a ``delibctl db merge``, opened so that nothing can be written to it.

Apart from :mod:`~delibctl.store.merge` because opening a store needs
:class:`~delibctl.store.sqlstore.Store`, which imports the merge to perform it: here the source
is opened, there it is copied, and neither module imports the other's importer.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy.engine import make_url

from delibctl.store.engine import check_sqlite_file, refuse_no_file, sqlite_path, where_of
from delibctl.store.errors import StoreError
from delibctl.store.sqlstore import Store
from delibctl.store.versions import head_revision, is_known_revision, stored_revision


def read_only_url(url: str) -> str:
    """``url`` opened so that nothing can be written: a SQLite file through ``mode=ro``."""
    path = sqlite_path(url)
    if path is None:
        return url  # a server database: the merge only reads it (SELECTs in read transactions)
    return "sqlite:///file:" + str(path.resolve()) + "?mode=ro&uri=true"


def _same_database(a: str, b: str) -> bool:
    pa, pb = sqlite_path(a), sqlite_path(b)
    if pa is not None and pb is not None:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
        return pa.resolve() == pb.resolve()
    if pa is None and pb is None:
        return make_url(a).render_as_string(hide_password=False) == make_url(b).render_as_string(hide_password=False)
    return False


@contextmanager
def open_source(url: str, target_url: str) -> Iterator[Store]:
    """The source store, read-only; StoreError in one line for a source that cannot be merged
    (missing, not a delibctl store, at an older schema revision, or the target itself)."""
    path = sqlite_path(url)
    where = where_of(url, path)
    if path is not None:
        refuse_no_file(path, "nothing to merge", role="source ", noun="store")
        check_sqlite_file(path)  # not SQLite, or cut short: said before SQLite opens it
    if _same_database(url, target_url):
        raise StoreError(f"the source {where} is the target store itself: nothing to merge")
    ro = read_only_url(url)
    revision = stored_revision(ro)
    if revision is not None and revision != head_revision() and is_known_revision(revision):
        quoted = str(path) if path is not None else where
        raise StoreError(
            f"the source {where} is at schema revision {revision}, this delibctl needs {head_revision()}: "
            f"upgrade the source first with `delibctl --db {quoted} db upgrade`"
        )
    try:
        store = Store.open(ro, create=False)
    except StoreError as exc:
        raise StoreError(f"source: {exc}") from None
    try:
        yield store
    finally:
        store.close()


__all__ = ["open_source", "read_only_url"]
