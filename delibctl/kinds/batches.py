"""A train or evaluate batch of one's own (``delibctl train``, ``delibctl evaluate``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from delibctl.kinds.base import StudyKind, Table, Where, load

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class BatchKind(StudyKind):
    """A batch reported alone (not as a study's part): its summary is a function of (store,
    name), its table ``columns`` and ``rows``, each ``"module:attr"``."""

    reported_as_part = False
    summariser: ClassVar[str]
    columns: ClassVar[str]
    rows: ClassVar[str]
    caption: ClassVar[str | None] = None  # a function of the summary: what the table's counts mean

    def batch(self, info: StudyInfo) -> Any:
        from delibctl.experiments.batch import Batch

        return Batch.from_dict(info.name, info.config)

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        return load(self.summariser)(store, info.name)  # type: ignore[no-any-return]

    def trials_planned(self, info: StudyInfo) -> int | None:
        return sum(p.trials for p in self.batch(info).plans)

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        caption = load(self.caption)(summary) if self.caption else None
        title = f"{self.name} batch {summary['study']}"
        return [Table(title, load(self.columns), load(self.rows)(summary), caption)]


class TrainBatch(BatchKind):
    """Experiment 1 on one's own: one process's training runs, learning into a profile set."""

    name = "train"
    help = "a train batch"
    summariser = "delibctl.experiments.subjects:train_summary"
    figures_of = "delibctl.report.catalogue:train_figures"
    columns, rows = "delibctl.report.subjects:TRAIN_COLUMNS", "delibctl.report.subjects:train_rows"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        batch = self.batch(info)
        plan = batch.plans[0]
        return f"{', '.join(p.selector for p in batch.plans)} x {plan.trials} trials, seed {plan.seed}"

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        load("delibctl.report.subjects:build_train_report")(summary, out)
        return summary

    def records(self, summary: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
        from delibctl.kinds.records import train_records

        return train_records(summary)


class EvaluateBatch(BatchKind):
    """Experiment 2 on one's own: one selector's runs."""

    name = "evaluate"
    help = "an evaluate batch"
    summariser = "delibctl.experiments.subjects:evaluate_summary"
    figures_of = "delibctl.report.catalogue:evaluate_figures"
    columns, rows = "delibctl.report.tables:EXPERIMENT2_COLUMNS", "delibctl.report.tables:experiment2_rows"
    caption = "delibctl.report.tables:part_caption"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        batch = self.batch(info)
        plan = batch.plans[0]
        return f"{plan.selector} x {len(batch.plans)} runs x {plan.trials} trials, seed {plan.seed}"

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        load("delibctl.report.subjects:build_evaluate_report")(store, summary, out)
        return summary

    def records(self, summary: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
        from delibctl.kinds.records import evaluate_records

        return evaluate_records(summary)
