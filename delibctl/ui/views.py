"""What the pages show, read from the store: plain values for the templates and the JSON
progress endpoint. Only reads (the store is opened read-only; nothing here marks a stale run
or writes a heartbeat: a run whose heartbeat is old is *shown* as probably dead)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from delibctl.kinds.base import Table
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import RunInfo, StudyInfo


@dataclass(frozen=True, slots=True)
class Progress:
    """Trials stored of trials planned over some runs, and how many runs are in each status."""

    done: int = 0
    planned: int = 0
    statuses: dict[str, int] = field(default_factory=dict)

    @property
    def pct(self) -> float:
        return 100.0 * self.done / self.planned if self.planned else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"done": self.done, "planned": self.planned, "pct": round(self.pct, 1), "statuses": self.statuses}


def progress_of(runs: list[RunInfo], planned: int | None = None) -> Progress:
    """``planned``: the trials the row's plan holds in all (its kind's ``trials_planned``), which
    its runs created so far may not reach yet."""
    statuses: dict[str, int] = {}
    for r in runs:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    in_runs = sum(r.trials_planned for r in runs)
    return Progress(sum(r.trials_done for r in runs), max(in_runs, planned or 0), statuses)


def _planned(info: StudyInfo) -> int | None:
    """The row's kind's ``trials_planned`` (None for a kind not registered, or a config this
    version cannot read: its runs' plans are shown)."""
    from delibctl.kinds.base import kind_of
    from delibctl.registry import STUDY_KINDS

    if info.kind not in STUDY_KINDS:
        return None
    try:
        return kind_of(str(info.kind)).trials_planned(info)
    except (ValueError, KeyError, TypeError):
        return None


@dataclass(frozen=True, slots=True)
class Row:
    """One study row (a study, group, sweep, batch, ...) as the pages list it."""

    name: str
    kind: str
    status: str
    created: str
    contents: str
    progress: Progress
    parent: str | None = None
    # What a researcher wrote of it (`delibctl batches tag / note / archive`).
    tags: tuple[str, ...] = ()
    note: str | None = None
    archived: bool = False


def _when(t: datetime | None) -> str:
    return "" if t is None else t.astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S")


def _contents(store: ExperienceStore, info: StudyInfo) -> str:
    """The kind's few words of `studies list` (empty for a kind not registered, or one whose
    config this version cannot read: a viewer shows what it can)."""
    from delibctl.kinds.base import kind_of
    from delibctl.registry import STUDY_KINDS

    if info.kind not in STUDY_KINDS:
        return ""
    try:
        return kind_of(str(info.kind)).contents(store, info)
    except (ValueError, KeyError, TypeError):
        return ""


def now_text() -> str:
    return _when(datetime.now(UTC))


def row_of(store: ExperienceStore, info: StudyInfo, runs: list[RunInfo] | None = None, *,
           contents: bool = True) -> Row:
    """``contents``: the kind's few words (a config read per row); the progress poll needs none."""
    runs = store.list_runs(study=info.name, parts=True) if runs is None else runs
    words = _contents(store, info) if contents else ""
    return Row(info.name, str(info.kind or "batch"), info.status, _when(info.created_at), words,
               progress_of(runs, _planned(info)), info.parent, tuple(info.tag_labels), info.note,
               info.archived_at is not None)


def overview(store: ExperienceStore, tags: Sequence[str] = (), show_all: bool = True, *,
             contents: bool = True) -> list[tuple[Row, list[Row]]]:
    """Every top-level row (what `studies list` shows), oldest first, with its parts; as
    `studies list --tag T` filters (a row or one of its parts carries every tag) and, without
    ``show_all``, not the archived ones."""
    from delibctl.store.records import shown_row

    everything = store.list_runs()
    by_batch: dict[str, list[RunInfo]] = {}
    for r in everything:
        by_batch.setdefault(r.study or "", []).append(r)
    infos = store.list_studies()
    children: dict[str, list[StudyInfo]] = {}
    for i in infos:
        if i.parent is not None:
            children.setdefault(i.parent, []).append(i)

    def below(name: str) -> list[RunInfo]:
        out = list(by_batch.get(name, ()))
        for child in children.get(name, ()):
            out += below(child.name)
        return out

    def shown(top: StudyInfo) -> bool:
        if not shown_row(top, (), show_all, False):
            return False
        return all(any(i.has_tag(t) for i in (top, *children.get(top.name, ()))) for t in tags)

    return [(row_of(store, i, below(i.name), contents=contents),
             [row_of(store, c, below(c.name), contents=contents) for c in children.get(i.name, ())])
            for i in infos if i.parent is None and shown(i)]


def run_dict(r: RunInfo, stale_after_s: float, now: datetime | None = None) -> dict[str, Any]:
    """A run for a page or the progress endpoint. ``stale``: 'running' with a heartbeat older
    than the store's threshold, which `runs list` would mark interrupted (the viewer only says so)."""
    now = now or datetime.now(UTC)
    heard = r.heartbeat_at or r.updated_at
    stale = r.status == "running" and heard is not None and (now - heard).total_seconds() > stale_after_s
    return {"id": r.id, "name": r.name, "batch": r.study, "kind": r.kind, "selector": r.selector, "status": r.status,
            "stale": stale, "done": r.trials_done, "planned": r.trials_planned,
            "pct": round(100.0 * r.trials_done / r.trials_planned, 1) if r.trials_planned else 0.0,
            "intercepted_pct": round(100.0 * r.interceptions / r.trials_done, 1) if r.trials_done else None,
            "updated": _when(r.updated_at)}


def progress(store: ExperienceStore, study: str | None) -> dict[str, Any]:
    """The JSON the pages poll: every batch's totals, or one row's (and its parts') runs."""
    if study is None:
        return {"rows": {row.name: {"status": row.status, **row.progress.as_dict()}
                         for top, parts in overview(store, contents=False) for row in (top, *parts)}}
    info = store.find_study(study)
    if info is None:
        raise LookupError(f"no study or batch named {study!r}")
    runs = store.list_runs(study=study, parts=True)
    parts = [row_of(store, c, contents=False) for c in store.list_studies(parent=study)]
    return {"study": study, "status": info.status, **progress_of(runs, _planned(info)).as_dict(),
            "runs": [run_dict(r, store.stale_after_s) for r in runs],
            "rows": {p.name: {"status": p.status, **p.progress.as_dict()} for p in parts}}


@dataclass(frozen=True, slots=True)
class Report:
    """What a page shows of a reportable row: its tables (as `report` prints them) and the names
    of its figures (drawn when asked for, see ui/figures.py); ``why`` when it has none."""

    tables: list[Table]
    figures: list[tuple[str, str]]  # (name, caption)
    why: str = ""


def finite(value: Any) -> Any:
    """JSON has no NaN or infinity: None in their place."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value
