"""What a report can be about: anything stored, and several of them side by side.

A *subject* is a reproduce study, a group of replicate studies, or a batch of one's own
(``train`` or ``evaluate``). ``summary`` computes what the report shows of one subject from the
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

from delibctl import __version__
from delibctl.experiments import study as st
from delibctl.experiments.analysis import (
    RunKey,
    TrialRow,
    _quiet,
    mean_interval,
    paired_test,
    reachability_ceiling,
    summarise,
)
from delibctl.experiments.batch import FORMAT as BATCH_FORMAT
from delibctl.experiments.batch import Batch
from delibctl.experiments.sensitivity import find_sensitivity, is_sensitivity, sensitivity_summary
from delibctl.experiments.sweep import find_sweep, is_sweep, sweep_summary

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# What a subject can be; a batch of a study (``STUDY:exp1``...) is reported with its study.
KINDS = ("study", "group", "train", "evaluate", "sweep", "sensitivity")


@dataclass(frozen=True, slots=True)
class Subject:
    name: str
    kind: str  # one of KINDS
    order: int  # the store's order of creation (its study row id)
    created: str = ""
    status: str = ""


def _part_of_study(store: ExperienceStore, name: str) -> str | None:
    """The study a batch ``STUDY:...`` belongs to, if it does."""
    head = name.split(":")[0]
    if head != name and (store.find_study(st.exp1_name(head)) is not None or st.find_group(store, head) is not None):
        return head
    return None


def listing(store: ExperienceStore) -> list[Subject]:
    """Every subject in the store, oldest first: groups, studies that are no group's member,
    and train/evaluate batches of one's own."""
    infos = store.list_studies()
    groups = [i for i in infos if i.config.get("format") == st.GROUP_FORMAT]
    members = {m for g in groups for m, _ in st.Group.from_dict(g.name, g.config).members}
    names = {i.name for i in infos}
    out: list[Subject] = []
    for info in infos:
        when = info.created_at.isoformat(timespec="seconds") if info.created_at else ""
        if info.config.get("format") == st.GROUP_FORMAT:
            out.append(Subject(info.name, "group", info.id, when, info.status))
        elif is_sweep(info.config):
            out.append(Subject(info.name, "sweep", info.id, when, info.status))
        elif is_sensitivity(info.config):
            out.append(Subject(info.name, "sensitivity", info.id, when, info.status))
        elif info.name.endswith(":exp1"):
            study = info.name.removesuffix(":exp1")
            if study not in members:
                out.append(Subject(study, "study", info.id, when, info.status))
        elif ":" in info.name and info.name.split(":")[0] + ":exp1" in names:
            continue  # a study's other batches
        elif info.config.get("format") == BATCH_FORMAT and info.config.get("kind") in ("train", "evaluate"):
            out.append(Subject(info.name, info.config["kind"], info.id, when, info.status))
    return out


def resolve(store: ExperienceStore, name: str) -> Subject:
    """The subject called ``name``; a clear error when there is none (or it is a study's part)."""
    for subject in listing(store):
        if subject.name == name:
            return subject
    study = _part_of_study(store, name)
    if study is not None:
        raise ValueError(f"{name!r} is part of the study {study!r}: report it with --study {study}")
    known = [s.name for s in listing(store)]
    hint = f" (stored: {', '.join(known[-8:])}{', ...' if len(known) > 8 else ''})" if known else " (the store is empty)"
    raise ValueError(f"nothing named {name!r} to report in this store{hint}")


def latest(store: ExperienceStore) -> Subject | None:
    """The subject made most recently (a robustness variant counts as its study's, not its own)."""
    from delibctl.experiments.robustness import is_variant

    everything = listing(store)
    points = {p["study"] for s in everything if s.kind == "sweep"
              for p in store.get_study(s.name).config.get("points", [])}  # a sweep's point counts as the sweep
    # and a sensitivity study's level batches count as the study
    points |= {lv["batch"] for s in everything if s.kind == "sensitivity"
               for lv in store.get_study(s.name).config.get("levels", [])}
    subjects = [s for s in everything if not is_variant(s.name) and s.name not in points]
    return max(subjects, key=lambda s: s.order) if subjects else None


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
    from scipy import stats

    if n == 0:
        return {"mean": math.nan, "low": math.nan, "high": math.nan}
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
    return {"mean": 100.0 * k / n, "low": 100.0 * ci.low, "high": 100.0 * ci.high}


def learning_curve(samples: Sequence[tuple[int, int, str, float, float]], blocks: int = 6) -> list[dict[str, Any]]:
    """Mean prediction error per arm (process, budget) in each of ``blocks`` equal stretches of
    training trials: how fast each arm's experience accrues, from a train batch's samples."""
    by_arm: dict[tuple[str, float], list[tuple[int, float]]] = {}
    for trial, _c, process, budget, error in samples:
        by_arm.setdefault((process, budget), []).append((trial, error))
    out: list[dict[str, Any]] = []
    for (process, budget), values in sorted(by_arm.items()):
        last = max(t for t, _ in values) + 1
        size = max(1, math.ceil(last / blocks))
        for start in range(0, last, size):
            errors = [e for t, e in values if start <= t < start + size]
            if errors:
                out.append({"process": process, "budget_ms": budget, "trials_done": min(start + size, last),
                            "mean_error_m": float(np.mean(errors)), "samples": len(errors)})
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
    if subject.kind == "evaluate":
        return evaluate_summary(store, subject.name)
    if subject.kind == "train":
        return train_summary(store, subject.name)
    if subject.kind == "sweep":
        sweep = find_sweep(store, subject.name)
        assert sweep is not None
        return sweep_summary(store, sweep)
    if subject.kind == "sensitivity":
        plan = find_sensitivity(store, subject.name)
        assert plan is not None
        return sensitivity_summary(store, plan)
    return {"kind": subject.kind, **st.study_summary(store, subject.name)}


# --------------------------------------------------------------------------- side by side

def _scenes(rows: Sequence[TrialRow]) -> dict[RunKey, tuple[int, ...]]:
    """Each run's trial seeds: two runs with the same seeds played the same scenes."""
    out: dict[RunKey, list[tuple[int, int]]] = {}
    for r in rows:
        out.setdefault(r.run_key, []).append((r.trial_index, r.seed))
    return {k: tuple(seed for _, seed in sorted(v)) for k, v in out.items()}


def _welch(a: Sequence[float], b: Sequence[float]) -> float:
    from scipy import stats

    if len(a) < 2 or len(b) < 2:
        return math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    with _quiet():
        return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def compare_rows(a: Sequence[TrialRow], b: Sequence[TrialRow]) -> dict[str, Any]:
    """Interceptions and reasoning time of ``a`` against ``b``: two-sided tests, paired over the
    runs that played the same scenes when there are at least two, else Welch's unpaired test."""
    sa, sb = summarise({"a": a, "b": b}).values()
    scenes_a, scenes_b = _scenes(a), _scenes(b)
    shared = sorted(k for k in set(scenes_a) & set(scenes_b) if scenes_a[k] == scenes_b[k])
    out: dict[str, Any] = {"paired_runs": len(shared),
                           "interceptions_diff_pct": sa.interceptions.mean - sb.interceptions.mean,
                           "time_ratio": sa.reasoning_ms.mean / sb.reasoning_ms.mean if sb.reasoning_ms.mean else math.nan}
    if len(shared) >= 2:
        out["test"] = "paired t (same scenes)"
        for key, per_a, per_b in (("interceptions_p", sa.per_run_interceptions, sb.per_run_interceptions),
                                  ("time_p", sa.per_run_ms, sb.per_run_ms)):
            out[key] = paired_test([per_a[k] for k in shared], [per_b[k] for k in shared])
        diffs = [sa.per_run_interceptions[k] - sb.per_run_interceptions[k] for k in shared]
        out["interceptions_diff_ci"] = mean_interval(diffs, bounds=(-100.0, 100.0)).as_dict()
    else:
        out["test"] = "Welch t (different scenes)"
        out["interceptions_p"] = _welch(list(sa.per_run_interceptions.values()), list(sb.per_run_interceptions.values()))
        out["time_p"] = _welch(list(sa.per_run_ms.values()), list(sb.per_run_ms.values()))
        out["interceptions_diff_ci"] = None
    return out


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

