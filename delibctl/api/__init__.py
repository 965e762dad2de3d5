"""The Python API: what the command line does, from a notebook or a script.

Open a store, list what it holds, read trials, samples, profiles and runs (with their
settings) as records or pandas DataFrames (pandas is an optional extra:
``pip install 'delibctl[pandas]'``); run a trial or a batch with the built-in processes and
selectors or with one's own (registered with :func:`register_process` /
:func:`register_selector`, or by entry points); ask what ``report`` says: a study's tables
(:func:`summary`), the tests between two (:func:`compare`), the report folder (:func:`report`).
Every function reads or writes through the store's own methods: the schema is not part of the
API. A name the store does not have is a :class:`StoreError`, a bad argument a ``ValueError``,
each one line (docs/api.md).
"""

from __future__ import annotations

from typing import Any

from delibctl.api.answers import compare, report, summary
from delibctl.api.running import (
    BatchResult,
    evaluate,
    feature_names,
    load_config,
    open_store,
    register_feature,
    register_process,
    register_selector,
    run_trial,
    train,
)
from delibctl.api.stored import profiles, runs, samples, studies, trials
from delibctl.config import DEFAULT, Config
from delibctl.registry import process_names, selector_names

# In reading order: the store, what it holds, what report says, running things, plugging in.
__all__ = [  # noqa: RUF022
    "open_store", "load_config", "DEFAULT", "Config", "StoreError",
    "studies", "runs", "trials", "samples", "profiles",
    "summary", "compare", "report",
    "run_trial", "train", "evaluate", "BatchResult",
    "register_process", "register_selector", "register_feature",
    "process_names", "selector_names", "feature_names",
]


def __getattr__(name: str) -> Any:
    # StoreError lives with the store's SQL code: imported when asked for, so that importing
    # the API loads no database code (a notebook that only plans runs never pays for it).
    if name == "StoreError":
        from delibctl.store.errors import StoreError

        return StoreError
    raise AttributeError(f"module 'delibctl.api' has no attribute {name!r}")


def __dir__() -> list[str]:
    # What a notebook's completion and dir(api) offer: the API, not the modules it is made of.
    return sorted(__all__)
