"""Sensitivity to wrong or incomplete profiles (issue 14, item 4; the paper's future work).

``delibctl sensitivity --profiles P --noise 0,0.05 --missing 0,0.25`` degrades the learnt set
P on two axes (experiments.degrade: Gaussian noise on every Q; a fraction of the class
entries removed) and evaluates the coordinator (the tolerance rule) on every degraded copy.
Every level plays the same scenes (the same seed, runs and trials: common random numbers),
so each level is paired run for run with level 0, which is the original set itself, always
evaluated once (the baseline both axes share), whether 0 is listed or not.

Each degraded copy is stored as a profile set of its own, ``P~noise=0.05,seed=S`` (the seed
is part of the name: another seed draws another copy), with P's provenance; each level's
evaluation is an evaluate batch ``N~noise=0.05`` (``N~baseline`` for level 0); and one row of
the studies table named N records the whole (``{"format": "delibctl-sensitivity/1", ...}``),
so ``--resume`` finishes it and ``report --study N`` draws it. The digest of P's entries is
recorded too: a P learnt into or imported over since is a different experiment, and
resuming it is refused. Planning, degrading and reading here; the store does the I/O.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.config import Config, from_mapping
from delibctl.coordination.profiles import ProfileTable
from delibctl.experiments.degrade import AXES, degrade
from delibctl.parsing import nonnegative_number
from delibctl.seeding import degradation_rng

if TYPE_CHECKING:
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.executor import Executor
    from delibctl.store.interface import ExperienceStore
    from delibctl.trial import TrialResult

SENSITIVITY_FORMAT = "delibctl-sensitivity/1"
SELECTOR = "coordinated"
BASELINE = "baseline"
MAX_LEVELS = 50  # per axis: more is a typo more often than a plan


class SensitivityError(ValueError):
    """Levels or a plan that cannot be run (said in one line)."""


@dataclass(frozen=True, slots=True)
class Level:
    axis: str  # "noise", "missing", or BASELINE (level 0 of both)
    level: float
    profile_set: str  # the set the level's coordinator reads
    batch: str  # the level's evaluate batch

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "level": self.level, "profile_set": self.profile_set, "batch": self.batch}


@dataclass(frozen=True, slots=True)
class Sensitivity:
    name: str
    profiles: str
    cfg: Config  # its experiment.seed is the seed of the scenes and of the degradations
    runs: int
    trials: int
    noise: tuple[float, ...]  # as given (0 stands for the baseline)
    missing: tuple[float, ...]
    profiles_digest: str  # of the original set's entries when the study started

    @property
    def seed(self) -> int:
        return self.cfg.experiment.seed

    @property
    def baseline(self) -> Level:
        return Level(BASELINE, 0.0, self.profiles, f"{self.name}~{BASELINE}")

    def level(self, axis: str, value: float) -> Level:
        if value == 0:
            return self.baseline
        label = f"{axis}={value:g}"
        return Level(axis, value, f"{self.profiles}~{label},seed={self.seed}", f"{self.name}~{label}")

    @property
    def levels(self) -> tuple[Level, ...]:
        """Every distinct evaluation: the baseline, then each axis's levels above 0."""
        out = [self.baseline]
        for axis, values in (("noise", self.noise), ("missing", self.missing)):
            out += [self.level(axis, v) for v in values if v != 0]
        return tuple(out)

    def axis_levels(self, axis: str) -> tuple[Level, ...]:
        """An axis's levels as drawn: 0 (the baseline) first, then the given ones in order."""
        values = self.noise if axis == "noise" else self.missing
        return (self.baseline, *(self.level(axis, v) for v in sorted(values) if v != 0))

    def to_dict(self) -> dict[str, Any]:
        return {"format": SENSITIVITY_FORMAT, "config": self.cfg.to_dict(), "profile_set": self.profiles,
                "profiles_digest": self.profiles_digest, "selector": SELECTOR, "seed": self.seed,
                "runs": self.runs, "trials": self.trials, "noise": list(self.noise), "missing": list(self.missing),
                "levels": [lv.to_dict() for lv in self.levels]}

    @staticmethod
    def from_dict(name: str, data: dict[str, Any]) -> "Sensitivity":
        if data.get("format") != SENSITIVITY_FORMAT:
            raise SensitivityError(f"{name}: not a sensitivity study")
        return Sensitivity(name, data["profile_set"], from_mapping(data["config"]), int(data["runs"]),
                           int(data["trials"]), tuple(map(float, data["noise"])), tuple(map(float, data["missing"])),
                           data["profiles_digest"])


def parse_levels(option: str, text: str, *, fraction: bool) -> tuple[float, ...]:
    """``0,0.05,0.1`` -> the levels; each a finite number >= 0 (a fraction: at most 1), none
    given twice, at least one."""
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise SensitivityError(f"{option}: expected comma-separated numbers (e.g. 0,0.05,0.1), got {text!r}")
    values = []
    for part in parts:
        value = nonnegative_number(part, not_a_number=f"{option}: {part!r} is not a number",
                                   out_of_range=f"{option}: levels must be finite numbers >= 0, got {part}",
                                   error=SensitivityError)
        if fraction and value > 1:
            raise SensitivityError(f"{option}: a fraction of entries is in [0, 1], got {part}")
        values.append(value + 0.0)  # -0.0 is 0
    if len(set(values)) != len(values):
        raise SensitivityError(f"{option}: {next(v for v in values if values.count(v) > 1):g} is given twice")
    if len(values) > MAX_LEVELS:
        raise SensitivityError(f"{option}: {len(values)} levels (at most {MAX_LEVELS})")
    return tuple(values)


def table_digest(table: ProfileTable) -> str:
    """sha256 of the entries (exact floats): whether a set is still the one degraded."""
    rows = [[c, d, t, p.q.hex(), p.count] for (c, d, t), p in table]
    return hashlib.sha256(json.dumps(rows).encode()).hexdigest()


def degraded(plan: Sensitivity, level: Level, original: ProfileTable) -> ProfileTable:
    """The level's table: deterministic in (seed, axis, level), so a rerun draws it again."""
    if level.axis == BASELINE:
        return original
    return degrade(original, level.axis, level.level, degradation_rng(plan.seed, AXES.index(level.axis), level.level))


def level_batch(plan: Sensitivity, level: Level) -> Batch:
    """The level's evaluate batch: the coordinator with the tolerance rule, reading the level's
    set, over the same runs and trials (the same seed: the same scenes) as every other level."""
    from delibctl.coordination.selectors import SelectionRule
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import RunPlan, evaluate_stream

    rule = SelectionRule("tolerance", plan.cfg.learning.tolerance)
    plans = tuple(RunPlan(kind="evaluate", selector=SELECTOR, seed=plan.seed, stream=evaluate_stream(r),
                          trials=plan.trials, budget_ms=None, learn=False, rule=rule)
                  for r in range(plan.runs))
    return Batch(level.batch, "evaluate", plan.cfg, plans, level.profile_set, False, parent=plan.name)


def find_sensitivity(store: ExperienceStore, name: str) -> Sensitivity | None:
    info = store.find_study(name)
    if info is None or info.kind != "sensitivity":
        return None
    return Sensitivity.from_dict(name, info.config)


# --------------------------------------------------------------------------- running

def check_can_start(store: ExperienceStore, plan: Sensitivity, original: ProfileTable) -> None:
    """Everything a new study would clash with, refused before anything is written: a name
    taken by a study or batch, or a degraded set's name holding other profiles."""
    if store.find_study(plan.name) is not None:
        raise SensitivityError(f"{plan.name!r} is stored already: pass --resume to finish it, or --name for another")
    for level in plan.levels:
        if store.find_study(level.batch) is not None:
            raise SensitivityError(f"a batch named {level.batch!r} exists: pass --name for another sensitivity study")
    _check_sets(store, plan, original)


def _check_sets(store: ExperienceStore, plan: Sensitivity, original: ProfileTable) -> list[Level]:
    """The levels whose set is still to be written; a set of a level's name that holds other
    profiles (imported over, or degraded from another P) is refused, never overwritten."""
    have = {n for n, _, _ in store.profile_set_names()}
    todo = []
    for level in plan.levels:
        if level.axis == BASELINE:
            continue
        if level.profile_set not in have:
            todo.append(level)
        elif store.load_profiles(level.profile_set) != degraded(plan, level, original):
            raise SensitivityError(f"profile set {level.profile_set!r} exists and holds other profiles than "
                                   f"{level.axis} {level.level:g} of {plan.profiles!r}: choose another --seed")
    return todo


def check_can_resume(store: ExperienceStore, plan: Sensitivity) -> ProfileTable:
    """The original set, unchanged since the study started (else refused: its levels would
    degrade another table than the baseline evaluated)."""
    original = store.load_profiles(plan.profiles)
    if table_digest(original) != plan.profiles_digest:
        raise SensitivityError(f"profile set {plan.profiles!r} changed since sensitivity study {plan.name!r} "
                               "started (learnt into or imported over): start a new one with --name")
    _check_sets(store, plan, original)
    return original


def trials_left(store: ExperienceStore, plan: Sensitivity) -> int:
    left = 0
    for level in plan.levels:
        done = sum(r.trials_done for r in store.list_runs(study=level.batch)) if store.find_study(level.batch) else 0
        left += plan.runs * plan.trials - done
    return left


def run_sensitivity(
    store: ExperienceStore,
    plan: Sensitivity,
    original: ProfileTable,
    executor: Executor,
    *,
    on_trial: Callable[[TrialResult], None] = lambda r: None,
) -> int:
    """Record the study (if new), write the degraded sets not yet stored, and run (or finish)
    every level's batch; a completed batch is left as it is. Returns the physics steps run."""
    from delibctl.experiments.batch import run_batch

    if store.find_study(plan.name) is None:
        store.create_study(name=plan.name, config=plan.to_dict(), seed=plan.seed, kind="sensitivity")
    provenance = store.profile_provenance(plan.profiles)
    for level in _check_sets(store, plan, original):
        store.replace_profiles(level.profile_set, degraded(plan, level, original), provenance)
    steps = 0
    for level in plan.levels:
        info = store.find_study(level.batch)
        if info is not None and info.status == "completed":
            continue
        outcome = run_batch(store, level_batch(plan, level), executor, resume=info is not None, on_trial=on_trial)
        steps += outcome.physics_steps
    store.set_study_status(plan.name, "completed")
    return steps


# --------------------------------------------------------------------------- reading

def _rows(store: ExperienceStore, batch: str) -> list[Any]:
    from delibctl.experiments.analysis import TrialRow

    if store.find_study(batch) is None:
        return []
    return [TrialRow(*r) for r in store.trial_rows(batch)]


def sensitivity_summary(store: ExperienceStore, plan: Sensitivity) -> dict[str, Any]:
    """Per axis and level: interceptions and modelled reasoning time per 100 trials (mean and
    t-based 95% CI over runs), and two-sided paired tests against level 0 over the runs that
    played the same scenes; a level not run yet is listed as not recorded."""
    from delibctl.version import __version__
    from delibctl.experiments.analysis import summarise
    from delibctl.experiments.comparison import compare_rows

    rows = {lv.batch: _rows(store, lv.batch) for lv in plan.levels}
    base = rows[plan.baseline.batch]
    sets = {n for n, _, _ in store.profile_set_names()}
    axes: dict[str, list[dict[str, Any]]] = {}
    for axis in AXES:
        out = []
        for level in plan.axis_levels(axis):
            mine = rows[level.batch]
            entries = len(store.load_profiles(level.profile_set)) if level.profile_set in sets else None
            item: dict[str, Any] = {"level": level.level, "profile_set": level.profile_set, "batch": level.batch,
                                    "entries": entries, "recorded": bool(mine)}
            if mine:
                s = summarise({SELECTOR: mine})[SELECTOR]
                item.update(runs=s.runs, trials=s.trials, interceptions_pct=s.interceptions.as_dict(),
                            reasoning_ms_per_100=s.reasoning_ms.as_dict())
                if level.axis != BASELINE and base:
                    item["against_level_0"] = compare_rows(mine, base)
            out.append(item)
        axes[axis] = out
    return {"kind": "sensitivity", "study": plan.name, "sensitivity": plan.name, "version": __version__,
            "selector": SELECTOR, "rule": {"name": "tolerance", "tolerance": plan.cfg.learning.tolerance},
            "profile_set": plan.profiles, "seed": plan.seed, "runs_planned": plan.runs, "trials_per_run": plan.trials,
            "noise": list(plan.noise), "missing": list(plan.missing), "config": plan.cfg.to_dict(), "axes": axes}

