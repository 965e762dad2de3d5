"""The figures and tables a page shows of a row or of a comparison, as `delibctl report` draws
them (the report's own drawing functions), rendered to PNG bytes in memory: nothing is written.

A summary is computed from the store once and kept while the runs below the row are unchanged
(their trial counts and statuses), so a page and its figures, and a page polled while nothing
runs, read the store once.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from delibctl.report.catalogue import Figures
    from delibctl.store.interface import ExperienceStore

_LOCK = threading.Lock()  # matplotlib is not thread-safe; requests are served from a thread pool
_CACHE: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
CACHE_SIZE = 16


def _state(store: ExperienceStore, names: Sequence[str]) -> tuple[Any, ...]:
    runs = [r for n in names for r in store.list_runs(study=n, parts=True)]
    return tuple((r.id, r.trials_done, r.status) for r in runs)


def cached(store: ExperienceStore, key: tuple[str, ...], compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``compute()``, or what it gave last for ``key`` while the runs below are as they were."""
    full = (key, _state(store, key[1:]))
    with _LOCK:
        if full in _CACHE:
            _CACHE.move_to_end(full)
            return _CACHE[full]
    value = compute()
    with _LOCK:
        _CACHE[full] = value
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def summary_of(store: ExperienceStore, name: str) -> dict[str, Any]:
    """The report's summary of the reportable row ``name`` (its kind's), ValueError if it is none."""
    from delibctl.experiments import subjects as sj

    subject = sj.resolve(store, name)
    return cached(store, ("summary", name), lambda: sj.summary(store, subject))


def comparison_of(store: ExperienceStore, names: Sequence[str]) -> dict[str, Any]:
    """What `report --study A --study B` compares (experiments/subjects.py's compare)."""
    from delibctl.experiments import subjects as sj

    chosen = [sj.resolve(store, n) for n in names]
    return cached(store, ("compare", *names), lambda: sj.compare(store, chosen))


def figures_of(summary: dict[str, Any]) -> Figures:
    """The figures of a summary, as its kind declares them (kinds.base.StudyKind.figures)."""
    from delibctl.kinds.base import kind_of

    return kind_of(summary["kind"]).figures(summary)  # type: ignore[no-any-return]


def comparison_figures(comparison: dict[str, Any]) -> Figures:
    from delibctl.report.catalogue import comparison_figures as figures

    return figures(comparison)


def png(draw: Callable[[], Figure]) -> bytes:
    """The figure ``draw()`` makes, as PNG bytes at the report's resolution."""
    from delibctl.report.canvas import png_data

    with _LOCK:
        return png_data(draw())
