"""A robustness variant reuses the base study's runs its change cannot reach (issue 30).

Identity, not chance: a variant says which setting it changes and whether the change reaches
only the selection rule (``Variant.rule_only``: the tolerance). Under such a variant a run whose
selector does not read the rule (``Selector.reads_rule``: training, held-out scoring, the fixed,
random, oracle and perfect selectors) computes exactly what the base study's same run computed,
if that run is the same plan: same name below the study, completed, stored by this version of
delibctl from the same commit on the same Python, pymunk and numpy (its recorded provenance), the
same trials, and the same recorded batch and plan but for the variant's setting,
the rule and which (and how many) selectors and runs the study has. Such a run reads the base
run's stored trials (``ExperienceStore.reference_trials``, revision 0011: one row's update, the
profiles they teach and the snapshots at the same checkpoints; a run resumed with some trials
of its own has the rest copied, ``copy_trials``) instead of being simulated; any other run is
simulated as before.
A run equal to the base's by chance (a time model that happens to give the same choices) is
never reused. Pure but for :func:`copy_run`, which writes through the store.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.coordination.profiles import ProfileTable
from delibctl.version import __version__

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# experiments.batch.Batch: batch.py imports this module, so its type is not imported back.
Batch = Any

# What a variant's config differs in from its base's without changing a run it shares with it:
# which selectors the study evaluates, and how many runs (robustness.variant_config).
STUDY_SHAPE = ("experiment.selectors", "experiment.runs")
# What of a run's provenance (store.records.PROVENANCE_KEYS) must equal this process's for
# its trials to be taken as this code's: an unknown commit (None) matches only another unknown.
CODE_KEYS = ("commit", "python", "pymunk", "numpy")
# A copy commits at most this many trials per transaction (and at every checkpoint).
CHUNK = 200
# A reused run with no trials of its own yet reads its source's rows (ExperienceStore.
# reference_trials, one row's update) rather than storing copies; False: copied as before
# issue 30's revision 0011 (the tests compare the two; nothing else sets it).
REFERENCE = True


@dataclass(frozen=True, slots=True)
class Reuse:
    """Where the runs of the variant study ``study`` may come from: the same runs of ``base``.
    ``setting`` is the variant's (``section.name``); ``rule_only``: its change reaches only the
    selection rule (False: every run may differ, nothing is reused)."""

    study: str
    base: str
    setting: str
    rule_only: bool

    def base_name(self, name: str | None) -> str | None:
        """The base study's name for a row of the variant (``S~v-r1:exp1/01-binary`` -> ``S-r1:exp1/01-binary``)."""
        if name is None or not name.startswith(self.study):
            return None
        return self.base + name[len(self.study):]

    def sources(self, store: ExperienceStore, batch: Batch, record: Mapping[str, Any]) -> dict[int, int]:
        """Plan index -> the id of the base's run it reuses, for the batch's plans that can."""
        if not self.rule_only:
            return {}
        from delibctl.experiments.environment import run_environment
        from delibctl.store.records import PLAN_INDEX

        here = _code(run_environment())
        out: dict[int, int] = {}
        for i, plan in enumerate(batch.plans):
            if plan.selector_class.reads_rule:
                continue
            twin = next((t for t in map(store.find_run, self._twin_names(batch, i)) if t is not None), None)
            if (twin is None or twin.status != "completed" or twin.package_version != __version__
                    or twin.provenance_json is None or _code(json.loads(twin.provenance_json)) != here
                    or twin.trials_done != plan.trials or twin.trials_planned != plan.trials):
                continue
            # As the store gives a run's config back (JSON: a tuple is a list).
            if self.same_run(twin.config, json.loads(json.dumps({**record, PLAN_INDEX: i})), i):
                out[i] = twin.id
        return out

    def _twin_names(self, batch: Batch, i: int) -> list[str]:
        """The names run ``i`` of the batch may have in the base: its own below the study, and,
        as a batch of one run is named without its run's suffix, with or without it."""
        base_batch = self.base_name(batch.name)
        if base_batch is None:
            return []
        own = base_batch + batch.run_name(i)[len(batch.name):]
        return [own, base_batch if own != base_batch else f"{base_batch}/{i + 1:02d}-{batch.plans[i].selector}"]

    def same_run(self, base: Mapping[str, Any], mine: Mapping[str, Any], index: int) -> bool:
        """Whether a base run's recorded config and the variant's run's (``index`` of its batch)
        are one plan but for what :data:`STUDY_SHAPE`, the variant's setting and the rule say."""
        if base.get("plan_index") != index or len(base.get("plans", ())) <= index:
            return False
        if self.base_name(mine.get("profile_set")) != base.get("profile_set"):  # None: both read none
            return False
        skip = {"config", "plans", "profile_set"}
        if {k: v for k, v in base.items() if k not in skip} != {k: v for k, v in mine.items() if k not in skip}:
            return False
        ignored = (*STUDY_SHAPE, self.setting)
        if without(base["config"], ignored) != without(mine["config"], ignored):
            return False
        return _plan(base, index) == _plan(mine, index)


def _code(provenance: Mapping[str, Any]) -> tuple[Any, ...]:
    """What of a run's provenance says which code computed it: the source commit and the
    versions of Python and of the libraries the simulation runs on (not the host, nor the
    database driver; a working tree's uncommitted edits are not seen)."""
    return tuple(provenance.get(k) for k in CODE_KEYS)


def _plan(record: Mapping[str, Any], index: int) -> dict[str, Any]:
    """Plan ``index`` of a recorded batch without its rule (a selector that reads none)."""
    return {k: v for k, v in record["plans"][index].items() if k != "rule"}


def without(config: Mapping[str, Any], paths: Collection[str]) -> dict[str, Any]:
    """``config`` (a Config's dict) without the settings named ``section.name``.

    >>> without({"a": {"x": 1, "y": 2}, "b": {"z": 3}}, ["a.x"])
    {'a': {'y': 2}, 'b': {'z': 3}}
    """
    drop: dict[str, set[str]] = {}
    for path in paths:
        section, _, name = path.partition(".")
        drop.setdefault(section, set()).add(name)
    return {s: ({k: v for k, v in body.items() if k not in drop[s]} if s in drop and isinstance(body, dict) else body)
            for s, body in config.items()}


def copy_run(store: ExperienceStore, batch: Batch, i: int, run_id: int, source_id: int, done: set[int],
             profiles: ProfileTable, checkpoint: Callable[[int], bool] | None,
             on_copied: Callable[[bool], None]) -> None:
    """Run ``i`` of the batch (``done``: its trials stored already) finished by copying the rest
    of its trials from run ``source_id``, committed at each checkpoint (``checkpoint(trials
    done)``, None: the run snapshots nothing) followed by its snapshot, as run_batch commits a
    simulated run's. ``on_copied(intercepted)`` is called for each trial once it is committed."""
    plan = batch.plans[i]
    writes = batch.learn and batch.profile_set is not None
    outcomes = {t.trial_index: t.outcome == "intercepted" for t in store.trials_for_runs([source_id])}
    if not done and REFERENCE:  # none of its own yet: read the source's rows (revision 0011)
        marks = [(f"{batch.run_name(i)}@{n}", n) for n in range(1, plan.trials + 1)
                 if checkpoint is not None and checkpoint(n)]
        store.reference_trials(source_id, run_id, batch.profile_set if writes else None, profiles if writes else None,
                               batch.cfg.learning.alpha if writes else None, marks)
        for k in range(plan.trials):
            on_copied(outcomes[k])
        return
    todo = [k for k in range(plan.trials) if k not in done]
    chunk: list[int] = []
    count = len(done)

    def flush() -> None:
        nonlocal profiles
        if not chunk:
            return
        learnt = store.copy_trials(source_id, run_id, list(chunk), batch.profile_set if writes else None,
                                   profiles if writes else None, batch.cfg.learning.alpha if writes else None)
        if learnt is not None:
            profiles = learnt
        for k in chunk:
            on_copied(outcomes[k])
        chunk.clear()

    for k in todo:
        chunk.append(k)
        count += 1
        if checkpoint is not None and checkpoint(count):
            flush()
            assert batch.profile_set is not None
            store.snapshot_profiles(batch.profile_set, f"{batch.run_name(i)}@{count}", run_id, count, profiles)
        elif len(chunk) >= CHUNK:
            flush()
    flush()
