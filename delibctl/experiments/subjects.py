"""What a report can be about: anything stored, and several of them side by side.

A *subject* is a row of the store of a registered study kind (registry.STUDY_KINDS: a
reproduce study, a group of replicates, a sweep, a train or evaluate batch of one's own, ...)
that is no other row's part. ``summary`` computes what the report shows of one subject from the
store; ``compare`` puts several side by side: every (subject, selector) with its intervals, and
tests between them, paired by run where the two ran the same scenes (the same trial seeds run
for run), unpaired (Welch) where they did not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np

from delibctl.version import __version__
from delibctl.experiments import study as st
from delibctl.experiments.analysis import TrialRow, reachability_ceiling, summarise
from delibctl.experiments.batch import Batch
from delibctl.experiments.comparison import compare_rows
from delibctl.parsing import did_you_mean
from delibctl.registry import STUDY_KINDS

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


@dataclass(frozen=True, slots=True)
class Subject:
    name: str
    kind: str  # a registered study kind (registry.STUDY_KINDS)
    order: int  # the store's order of creation (its study row id)
    created: str = ""
    status: str = ""


def kinds() -> tuple[str, ...]:
    """What a subject can be: the registered study kinds."""
    return STUDY_KINDS.names()


def _subject(info: StudyInfo) -> Subject:
    when = info.created_at.isoformat(timespec="seconds") if info.created_at else ""
    return Subject(info.name, str(info.kind), info.id, when, info.status)


def listing(store: ExperienceStore) -> list[Subject]:
    """Every subject in the store, oldest first: the rows of a registered kind that are no
    other row's part (a study's batches, a group's members, a sweep's points, a study's
    variants are reported with what they belong to)."""
    known = set(kinds())
    return [_subject(i) for i in store.list_studies(top=True) if i.kind in known]


def resolve(store: ExperienceStore, name: str) -> Subject:
    """The subject called ``name``; a clear error when there is none (or it is a part that is
    reported with what it belongs to, as a study's batches are)."""
    info = store.find_study(name)
    if info is not None and info.kind in kinds():
        if info.parent is None or STUDY_KINDS.load(info.kind).reported_as_part:
            return _subject(info)
    if info is not None and info.parent is not None:
        owner = store.get_study(info.parent)
        raise ValueError(f"{name!r} is part of the {owner.kind} {owner.name!r}: report it with --study {owner.name}")
    known = [s.name for s in listing(store)]
    hint = f" (stored: {', '.join(known[-8:])}{', ...' if len(known) > 8 else ''})" if known else " (the store is empty)"
    raise ValueError(f"nothing named {name!r} to report in this store{did_you_mean(name, known)}{hint}")


def latest(store: ExperienceStore) -> Subject | None:
    """The subject made most recently."""
    everything = listing(store)
    return everything[-1] if everything else None


# --------------------------------------------------------------------------- one subject

def _batch(store: ExperienceStore, name: str) -> Batch:
    info = store.get_study(name)
    return Batch.from_dict(info.name, info.config)


def _rows(store: ExperienceStore, name: str, replicate: int = 0) -> list[TrialRow]:
    return [TrialRow(*r, replicate=replicate) for r in store.trial_rows(name)]


def selector_rows(store: ExperienceStore, subject: Subject) -> dict[str, list[TrialRow]]:
    """The experiment-2 trial rows of a study or group (every selector), or of an evaluate batch."""
    if subject.kind == "evaluate":
        return {_batch(store, subject.name).plans[0].selector: _rows(store, subject.name)}
    if subject.kind == "train":
        return {}
    group = st.find_group(store, subject.name)
    members = [subject.name] if group is None else [m for m, _ in group.members]
    out: dict[str, list[TrialRow]] = {}
    for k, member in enumerate(members, 0 if group is None else 1):
        info = store.find_study(st.exp1_name(member))
        if info is None:
            continue  # an unfinished group's missing replicate
        for selector in st.evaluated(Batch.from_dict(info.name, info.config).cfg):
            if store.find_study(st.exp2_name(member, selector)) is not None:
                out.setdefault(selector, []).extend(_rows(store, st.exp2_name(member, selector), k))
    return out


def evaluate_summary(store: ExperienceStore, name: str) -> dict[str, Any]:
    """An evaluate batch: its selector's measures over its runs, the ceiling, the runs."""
    batch = _batch(store, name)
    plan = batch.plans[0]
    rows = selector_rows(store, Subject(name, "evaluate", 0))
    summary = summarise(rows)
    ceiling = reachability_ceiling(rows)
    per_run = summary[plan.selector].per_run_interceptions if plan.selector in summary else {}
    return {
        "kind": "evaluate", "study": name, "version": __version__, "config": batch.cfg.to_dict(),
        "selector": plan.selector, "profile_set": batch.profile_set, "learn": batch.learn,
        "rule": {"name": plan.rule.name, "tolerance": plan.rule.tolerance,
                 "deadline_ms": None if math.isinf(plan.rule.deadline_ms) else plan.rule.deadline_ms,
                 "quality": plan.rule.quality} if plan.selector == "coordinated" else None,
        "budget_ms": plan.budget_ms, "runs_planned": len(batch.plans), "trials_per_run": plan.trials,
        "experiment2": {k: v.as_dict() for k, v in summary.items()},
        "ceiling": None if ceiling is None else ceiling.as_dict(),
        "per_run": [{"run": k[1], "interceptions_pct": v} for k, v in sorted(per_run.items())],
    }


def _binomial(k: int, n: int) -> dict[str, float]:
    """k of n as a % with its exact (Clopper-Pearson) 95% interval: a training run is one run,
    so its trials, not runs, are the sample."""
    from delibctl.experiments.significance import clopper_pearson

    if n == 0:
        return {"mean": math.nan, "low": math.nan, "high": math.nan}
    low, high = clopper_pearson(k, n, 0.95)
    return {"mean": 100.0 * k / n, "low": 100.0 * low, "high": 100.0 * high}


def learning_curve(samples: Sequence[tuple[int, int, str, float, float]], blocks: int = 6) -> list[dict[str, Any]]:
    """Mean prediction error per arm (process, budget) in each of ``blocks`` equal stretches of
    training trials: how fast each arm's experience accrues, from a train batch's samples; with
    the Student-t 95% interval of the stretch's per-trial mean errors (low_m, high_m; equal to
    the mean when one trial)."""
    from delibctl.experiments.analysis import mean_interval

    by_arm: dict[tuple[str, float], list[tuple[int, float]]] = {}
    for trial, _c, process, budget, error in samples:
        by_arm.setdefault((process, budget), []).append((trial, error))
    out: list[dict[str, Any]] = []
    for (process, budget), values in sorted(by_arm.items()):
        last = max(t for t, _ in values) + 1
        size = max(1, math.ceil(last / blocks))
        for start in range(0, last, size):
            errors = [(t, e) for t, e in values if start <= t < start + size]
            if errors:
                per_trial: dict[int, list[float]] = {}
                for t, e in errors:
                    per_trial.setdefault(t, []).append(e)
                iv = mean_interval([float(np.mean(v)) for v in per_trial.values()], bounds=(0.0, math.inf))
                out.append({"process": process, "budget_ms": budget, "trials_done": min(start + size, last),
                            "mean_error_m": float(np.mean([e for _, e in errors])), "samples": len(errors),
                            "low_m": iv.low, "high_m": iv.high})
    return out


def train_summary(store: ExperienceStore, name: str) -> dict[str, Any]:
    """A train batch: per process its trials, interceptions (exact interval over trials) and
    reasoning time, and the learning curve of every arm."""
    batch = _batch(store, name)
    runs = store.batch_summary(name)["runs"]
    training = [{
        "process": r["selector"], "run": r["name"], "status": r["status"], "trials": r["trials"],
        "planned": next((p.trials for p in batch.plans if p.selector == r["selector"]), r["trials"]),
        "interceptions_pct": _binomial(r["intercepted"], r["trials"]), "goals": r["goals"],
        "reasoning_ms_per_100": 100.0 * r["modelled_ms"] / r["trials"] if r["trials"] else math.nan,
    } for r in runs]
    return {"kind": "train", "study": name, "version": __version__, "config": batch.cfg.to_dict(),
            "profile_set": batch.profile_set, "training": training,
            "learning_curve": learning_curve(store.train_samples(name))}


def summary(store: ExperienceStore, subject: Subject) -> dict[str, Any]:
    """What the report shows of ``subject``: its kind's summary."""
    # Through the registry, not an import: the kinds are an outer layer (docs/architecture.md).
    return STUDY_KINDS.load(subject.kind)().summary(store, store.get_study(subject.name))  # type: ignore[no-any-return]


def compare(store: ExperienceStore, subjects: Sequence[Subject]) -> dict[str, Any]:
    """Several subjects side by side: their rows, the tests between them, their training curves.

    Between two subjects, each selector both ran is compared with itself; two evaluate batches
    of different selectors are compared with each other. Train batches have no experiment-2
    rows: they appear with their training table only.
    """
    rows = {s.name: selector_rows(store, s) for s in subjects}
    table: list[dict[str, Any]] = []
    for s in subjects:
        for selector, summary_ in summarise(rows[s.name]).items():
            table.append({"subject": s.name, **summary_.as_dict()})
    tests: list[dict[str, Any]] = []
    for x, y in combinations(subjects, 2):
        rx, ry = rows[x.name], rows[y.name]
        common = [sel for sel in rx if sel in ry]
        pairs = [(sel, sel) for sel in common] or [(a, b) for a in rx for b in ry]
        for a, b in pairs:
            tests.append({"a": x.name, "a_selector": a, "b": y.name, "b_selector": b, **compare_rows(rx[a], ry[b])})
    parts = {s.name: summary(store, s) for s in subjects}
    return {
        "kind": "comparison", "version": __version__,
        "subjects": [{"name": s.name, "kind": s.kind, "seed": parts[s.name]["config"]["experiment"]["seed"]}
                     for s in subjects],
        "experiment2": table, "tests": tests,
        "experiment1": {n: p["experiment1"] for n, p in parts.items() if "experiment1" in p},
        "learning_curves": {n: p["learning_curve"] for n, p in parts.items() if "learning_curve" in p},
        "ceilings": {n: p.get("ceiling") for n, p in parts.items() if p.get("ceiling") is not None},
        "parts": parts,
    }

