"""The store's names as callers have always imported them (``from delibctl.store.storage import ...``).

The store itself is split by concern: :mod:`~delibctl.store.interface` (what a store promises),
:mod:`~delibctl.store.errors`, :mod:`~delibctl.store.engine` (URLs, file checks, engines),
:mod:`~delibctl.store.versions` (alembic revisions and the upgrade), :mod:`~delibctl.store.records`
(the records handed back) and :mod:`~delibctl.store.sqlstore` (the SQLAlchemy :class:`Store`).
"""

from delibctl.store.engine import (
    BUSY_TIMEOUT_MS,
    DEFAULT_URL,
    ENV_VAR,
    VERSION_TABLE,
    _check_sqlite_file,
    _make_engine,
    resolve_url,
    sqlite_path,
)
from delibctl.store.errors import StoreError, _translate
from delibctl.store.records import RunInfo, StudyInfo, TrialRow
from delibctl.store.rows import no_profile_set
from delibctl.store.sqlstore import STALE_AFTER_S, Store
from delibctl.store.versions import (
    HEAD_REVISION,
    HOLD_UPGRADE_ENV,
    _alembic_config,
    _scripts,
    head_revision,
    stored_revision,
    upgrade,
)

__all__ = [
    "BUSY_TIMEOUT_MS",
    "DEFAULT_URL",
    "ENV_VAR",
    "HEAD_REVISION",
    "HOLD_UPGRADE_ENV",
    "STALE_AFTER_S",
    "VERSION_TABLE",
    "RunInfo",
    "Store",
    "StoreError",
    "StudyInfo",
    "TrialRow",
    "_alembic_config",
    "_check_sqlite_file",
    "_make_engine",
    "_scripts",
    "_translate",
    "head_revision",
    "no_profile_set",
    "resolve_url",
    "sqlite_path",
    "stored_revision",
    "upgrade",
]
