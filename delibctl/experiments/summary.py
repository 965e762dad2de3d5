"""A study's whole summary: its own tables and claims (experiments/study.py) with what the
parts that study it say (robustness variants, the decomposition). Above all three, so none of
them imports another's summary."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from delibctl.config import from_mapping
from delibctl.experiments import decomposition as dc
from delibctl.experiments import robustness as rb
from delibctl.experiments.batch import Batch
from delibctl.experiments.study import base_summary, exp1_name

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore


def study_summary(store: ExperienceStore, study: str, robustness: bool = True,
                  decomposition: bool = True) -> dict[str, Any]:
    """Everything the report shows, computed from the store: of one study, or of a group.

    ``robustness``: also the table of the study's variants recorded in the store
    (experiments/robustness.py), under the key ``robustness`` (None when there are none).
    ``decomposition``: also where perfect prediction's lead over always-quantitative comes
    from (experiments/decomposition.py), under the key ``decomposition`` (None when the store
    has no finished decomposition of the study).
    """
    summary = base_summary(store, study)
    # Claims are meant for seeds the constants were not chosen on (docs/decisions.md, "tuning").
    cfg = from_mapping(summary["config"])
    seeds = [m["seed"] for m in summary["group"]["members"]] if "group" in summary else [cfg.experiment.seed]
    summary["tuning_seeds_used"] = sorted(set(seeds) & set(cfg.tuning.seeds))
    names = [m["study"] for m in summary["group"]["members"]] if "group" in summary else [study]
    infos = [store.find_study(exp1_name(n)) for n in names]
    summary["legacy"] = any(Batch.from_dict(i.name, i.config).legacy for i in infos if i is not None)
    if robustness:
        summary["robustness"] = rb.table(store, study, base_summary, summary)
    if decomposition:
        summary["decomposition"] = dc.table(store, study)
    return summary
