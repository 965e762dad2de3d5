"""What the store hands back: plain records of runs, studies, trials and merges, no sessions;
and what a batch records of its runs for ``db check`` to read (:class:`ScoredArms`).

Both sides of the store's seam use these: :mod:`~delibctl.store.interface` names them in what it
promises and the implementations (:mod:`~delibctl.store.sqlstore`, :mod:`~delibctl.store.merge`)
build them, so they live here, importing nothing of the store's: the promise then depends on
no implementation module.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime
from typing import Any, ClassVar

# A run's config (its batch's record) says which of the batch's ``plans`` the run is, by index.
PLAN_INDEX = "plan_index"

# What a run records of where it ran (revision 0009), in this order when shown.
PROVENANCE_KEYS = ("commit", "dirty", "python", "pymunk", "numpy", "sqlalchemy", "host")

_TAG_KEY = re.compile(r"[A-Za-z0-9_.:@+-]{1,60}")
TAG_VALUE_MAX = 200


def parse_tag(text: str) -> tuple[str, str | None]:
    """``key=value`` or ``word`` as (key, value or None); ValueError for anything else (a key
    is letters, digits and ``_ . : @ + -``, at most 60 of them; a value at most 200 characters)."""
    key, sep, value = text.partition("=")
    if not _TAG_KEY.fullmatch(key):
        raise ValueError(f"tag {text!r}: a tag is key=value or a word, the key made of letters, digits and _.:@+-")
    if sep and (not value or len(value) > TAG_VALUE_MAX or any(not c.isprintable() for c in value)):
        raise ValueError(f"tag {text!r}: the value must be 1 to {TAG_VALUE_MAX} printable characters")
    return key, (value if sep else None)


def tag_label(key: str, value: str | None) -> str:
    return key if value is None else f"{key}={value}"


def tags_from_json(text: str | None) -> tuple[tuple[str, str | None], ...]:
    """The stored tags (a JSON object) as sorted pairs; () for NULL or anything unreadable."""
    if not text:
        return ()
    try:
        value = json.loads(text)
    except ValueError:
        return ()
    if not isinstance(value, dict):
        return ()
    return tuple(sorted((str(k), None if v is None else str(v)) for k, v in value.items()))


def tags_to_json(tags: Mapping[str, str | None]) -> str | None:
    return json.dumps(dict(sorted(tags.items()))) if tags else None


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
    # Revision 0009: where the run ran (see :data:`PROVENANCE_KEYS`) as JSON; None: not recorded.
    provenance_json: str | None = None
    # Revision 0011: the run whose trials this run reads as its own (stored once), or None.
    source_run_id: int | None = None

    @property
    def config(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.config_json)
        return value

    @property
    def provenance(self) -> dict[str, Any] | None:
        """What the run recorded of where it ran (None: stored before revision 0009)."""
        if self.provenance_json is None:
            return None
        value = json.loads(self.provenance_json)
        return value if isinstance(value, dict) else None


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
    # What the row is (a registered study kind: "batch", "study", "group", "sweep", ...) and the
    # row it belongs to (a study's batch, a group's member, a variant's base), as recorded when
    # it was made (revision 0008): a name is only a label.
    kind: str | None = None
    parent: str | None = None
    # Revision 0009 (issue 28): what a researcher wrote of the row: tags (key, value) by key, a
    # word tag's value None; a note; when it was archived (hidden from the default lists).
    tags: tuple[tuple[str, str | None], ...] = ()
    note: str | None = None
    archived_at: datetime | None = None

    @property
    def config(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.config_json)
        return value

    @property
    def tag_labels(self) -> list[str]:
        """The tags as written: ``key=value`` or ``word``."""
        return [tag_label(k, v) for k, v in self.tags]

    def has_tag(self, query: str) -> bool:
        """``key=value``: that tag; ``word``: a word tag or any tag of that key."""
        key, value = parse_tag(query)
        return any(k == key and (value is None or v == value) for k, v in self.tags)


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


@dataclass(frozen=True, slots=True)
class ScoredArms:
    """What each cycle of a run's trials scores, one sample per arm: fixed by the run's plan and
    the processes built for it, so recorded in the stored plan (key :attr:`KEY`) when its batch
    is created, and read back by ``db check`` instead of building the predictors again.

    ``arms``: the (process, budget in ms) of each sample a cycle scores; None when a cycle
    scores only the arm that acts (the selector's choice, made as the cycle runs)."""

    per_cycle: int
    arms: tuple[tuple[str, float], ...] | None = None

    KEY: ClassVar[str] = "scored"

    def __post_init__(self) -> None:
        if self.per_cycle < 1 or (self.arms is not None and len(self.arms) != self.per_cycle):
            raise ValueError(f"{self.per_cycle} sample(s) a cycle for arms {self.arms}")

    def as_dict(self) -> dict[str, Any]:
        return {"per_cycle": self.per_cycle, "arms": None if self.arms is None else [[d, t] for d, t in self.arms]}

    @staticmethod
    def from_dict(value: object) -> ScoredArms:
        """The record as stored; ValueError for anything else (a spoilt or foreign record)."""
        if not isinstance(value, Mapping):
            raise ValueError(f"not a record of scored arms: {value!r}")
        n, arms = value.get("per_cycle"), value.get("arms")
        if not isinstance(n, int) or isinstance(n, bool):
            raise ValueError(f"per_cycle: not a count: {n!r}")
        if arms is None:
            return ScoredArms(n)
        if not isinstance(arms, list) or not all(
            isinstance(a, list) and len(a) == 2 and isinstance(a[0], str)
            and isinstance(a[1], (int, float)) and not isinstance(a[1], bool) for a in arms
        ):
            raise ValueError(f"arms: not a list of [process, budget_ms]: {arms!r}")
        return ScoredArms(n, tuple((d, float(t)) for d, t in arms))


def shown_row(info: Any, tags: Sequence[str] | None, show_all: bool, archived: bool) -> bool:
    """Whether a listing shows the row (a StudyInfo, or a chain of them: a batch and the rows
    above it, any of which may carry the tag; the top one says whether it is archived; an
    empty chain, a run of no batch, has no tags and is not archived)."""
    chain = info if isinstance(info, list) else [info]
    hidden = bool(chain) and chain[-1].archived_at is not None
    if (archived and not hidden) or (hidden and not (show_all or archived)):
        return False
    return all(any(i.has_tag(t) for i in chain) for t in tags or ())
