"""What the store hands back: plain records of runs, studies, trials and merges, no sessions.

Both sides of the store's seam use these: :mod:`~delibctl.store.interface` names them in what it
promises and the implementations (:mod:`~delibctl.store.sqlstore`, :mod:`~delibctl.store.merge`)
build them, so they live here, importing nothing of the store's: the promise then depends on
no implementation module.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from datetime import datetime
from typing import Any


@dataclass(frozen=True, slots=True)
class RunInfo:
    id: int
    name: str
    study: str | None
    kind: str
    selector: str
    process: str | None
    profile_set: str | None
    learn: bool
    config_json: str
    seed: int
    run_index: int
    trials_planned: int
    package_version: str
    status: str
    created_at: datetime  # aware, UTC
    updated_at: datetime
    heartbeat_at: datetime | None
    trials_done: int
    interceptions: int

    @property
    def config(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.config_json)
        return value


@dataclass(frozen=True, slots=True)
class TrialRow:
    run_id: int
    trial_index: int
    seed: int
    outcome: str
    duration_s: float
    steps: int
    extra_steps: int
    modelled_ms: float
    cycles: int
    touched: bool | None  # None: stored before revision 0004, not recorded
    goal_bound: bool | None
    reachable: bool | None


@dataclass(frozen=True, slots=True)
class StudyInfo:
    id: int
    name: str
    config_json: str
    seed: int
    status: str
    created_at: datetime

    @property
    def config(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.config_json)
        return value


@dataclass
class MergeReport:
    """What a merge did (or, refused, would not do)."""

    source: str
    target: str
    prefix: str
    copied: list[str] = field(default_factory=list)  # study names as stored in the target
    skipped: list[str] = field(default_factory=list)  # already there with identical content
    counts: dict[str, int] = field(default_factory=dict)  # rows written, by table
    left_out: list[str] = field(default_factory=list)  # what no study refers to, so not copied

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
