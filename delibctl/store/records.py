"""What the store hands back: plain frozen records of runs, studies and trials, no sessions."""

from __future__ import annotations

import json
from dataclasses import dataclass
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
