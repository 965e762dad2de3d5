"""A train or evaluate batch of one's own (``delibctl train``, ``delibctl evaluate``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.kinds.base import StudyKind, Table, Where

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


def _batch(info: StudyInfo) -> Any:
    from delibctl.experiments.batch import Batch

    return Batch.from_dict(info.name, info.config)


class TrainBatch(StudyKind):
    """Experiment 1 on one's own: one process's training runs, learning into a profile set."""

    name = "train"
    help = "a train batch"
    reported_as_part = False

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        from delibctl.experiments.subjects import train_summary

        return train_summary(store, info.name)

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        batch = _batch(info)
        plan = batch.plans[0]
        return f"{', '.join(p.selector for p in batch.plans)} x {plan.trials} trials, seed {plan.seed}"

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.subjects import build_train_report

        build_train_report(summary, out)
        return summary

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        from delibctl.report.subjects import TRAIN_COLUMNS, train_rows

        return [Table(f"train batch {summary['study']}", TRAIN_COLUMNS, train_rows(summary))]


class EvaluateBatch(StudyKind):
    """Experiment 2 on one's own: one selector's runs."""

    name = "evaluate"
    help = "an evaluate batch"
    reported_as_part = False

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        from delibctl.experiments.subjects import evaluate_summary

        return evaluate_summary(store, info.name)

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        batch = _batch(info)
        plan = batch.plans[0]
        return f"{plan.selector} x {len(batch.plans)} runs x {plan.trials} trials, seed {plan.seed}"

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.subjects import build_evaluate_report

        build_evaluate_report(store, summary, out)
        return summary

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        from delibctl.report.build import EXPERIMENT2_COLUMNS, experiment2_rows

        return [Table(f"evaluate batch {summary['study']}", EXPERIMENT2_COLUMNS, experiment2_rows(summary))]
