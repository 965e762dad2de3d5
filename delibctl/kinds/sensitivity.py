"""A sensitivity study: the coordinator on degraded copies of a profile set (experiments/sensitivity.py)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.kinds.base import StudyKind, Table, Where

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class SensitivityKind(StudyKind):
    name = "sensitivity"
    help = "a sensitivity study"

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        from delibctl.experiments.sensitivity import Sensitivity, sensitivity_summary

        return sensitivity_summary(store, Sensitivity.from_dict(info.name, info.config))

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        from delibctl.experiments.sensitivity import Sensitivity

        plan = Sensitivity.from_dict(info.name, info.config)
        return (f"{len(plan.levels)} levels of {plan.profiles!r} x {plan.runs} runs x {plan.trials} trials, "
                f"seed {plan.seed}")

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.sensitivity import build_sensitivity_report

        build_sensitivity_report(summary, out)
        return summary

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        from delibctl.report.sensitivity import SENSITIVITY_COLUMNS, sensitivity_rows

        return [Table(f"sensitivity {summary['sensitivity']}", SENSITIVITY_COLUMNS, sensitivity_rows(summary))]
