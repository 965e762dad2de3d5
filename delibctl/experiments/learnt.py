"""Fitting the selectors that learn from stored samples (issue 29), once per batch.

A selector class that ``reads_samples`` (the ``learnt`` coordinator) is fitted when its batch
starts, in the process that runs the batch, from the samples of the training runs that learnt
the batch's profile set (experiment 1's, in a study), with their raw features; the fitted
value rides in the run's plan (``RunPlan.fitted``) to every worker. Nothing of it is stored: a
resumed batch fits it again from the same samples and the same seed, so it is the same.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from delibctl.config import Config
from delibctl.coordination.selectors import SelectorContext
from delibctl.experiments.runs import RunPlan, all_arms, built_processes, plan_processes
from delibctl.perception import layout_of
from delibctl.seeding import selection_seed

if TYPE_CHECKING:  # the interface only: no database code imported by a batch
    from delibctl.store.interface import ExperienceStore


def training_samples(store: ExperienceStore, profile_set: str) -> np.ndarray:
    """The samples (with features) of every training run that learnt into ``profile_set``."""
    runs = [r.id for r in store.list_runs(kind="train") if r.profile_set == profile_set and r.learn]
    if not runs:
        raise ValueError(f"--selector learnt: no training run learnt profile set {profile_set!r}; "
                         "it learns its classes from those runs' samples")
    return store.samples_for_runs(runs, features=True)


def fit_plans(store: ExperienceStore, plans: Sequence[RunPlan], profile_set: str | None,
              cfg: Config) -> tuple[RunPlan, ...]:
    """``plans`` with every plan whose selector reads samples fitted (one fit per distinct
    selector, parameters, rule and seed); ValueError (one line) if it cannot be."""
    wanted = [p for p in plans if p.selector_class.reads_samples and p.fitted is None]
    if not wanted:
        return tuple(plans)
    if profile_set is None:
        raise ValueError(f"--selector {wanted[0].selector}: needs a profile set whose training runs it "
                         "learns from")
    samples = training_samples(store, profile_set)
    classes = layout_of(cfg.perception, cfg.world).count
    fitted: dict[tuple[Any, ...], Any] = {}
    out = []
    for plan in plans:
        if plan in wanted:
            key = (plan.selector, plan.params, plan.rule, plan.seed)
            if key not in fitted:
                arms = all_arms(built_processes(cfg, plan_processes(plan)))
                context = SelectorContext(plan.selector, arms, plan.rule, cfg.learning, params=plan.params)
                # The run's seed, through the one helper that makes a selection-core seed of it.
                fitted[key] = plan.selector_class.fit(samples, context, classes=classes,
                                                      seed=selection_seed(plan.seed))
            plan = dataclasses.replace(plan, fitted=fitted[key])
        out.append(plan)
    return tuple(out)
