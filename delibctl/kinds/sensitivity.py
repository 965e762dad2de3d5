"""A sensitivity study: the coordinator on degraded copies of a profile set (experiments/sensitivity.py)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from delibctl.kinds.base import PlannedKind

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class SensitivityKind(PlannedKind):
    name = "sensitivity"
    help = "a sensitivity study"
    figures_of = "delibctl.report.catalogue:sensitivity_figures"
    plan = "delibctl.experiments.sensitivity:Sensitivity"
    summariser = "delibctl.experiments.sensitivity:sensitivity_summary"
    builder = "delibctl.report.sensitivity:build_sensitivity_report"
    columns = "delibctl.report.sensitivity:SENSITIVITY_COLUMNS"
    rows = "delibctl.report.sensitivity:sensitivity_rows"
    title = "sensitivity {sensitivity}"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        plan = self.read_plan(info)
        return (f"{len(plan.levels)} levels of {plan.profiles!r} x {plan.runs} runs x {plan.trials} trials, "
                f"seed {plan.seed}")
