"""A sweep: one study (or group) per point of a grid of settings (experiments/sweep.py)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from delibctl.kinds.base import PlannedKind

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class SweepKind(PlannedKind):
    name = "sweep"
    help = "a sweep over settings"
    figures_of = "delibctl.report.catalogue:sweep_figures"
    plan = "delibctl.experiments.sweep:Sweep"
    summariser = "delibctl.experiments.sweep:sweep_summary"
    builder = "delibctl.report.sweep:build_sweep_report"
    columns, rows = "delibctl.report.sweep:SWEEP_COLUMNS", "delibctl.report.sweep:sweep_rows"
    title = "sweep {sweep}"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        sweep = self.read_plan(info)
        return f"{len(sweep.points)} points of " + " x ".join(k for k, _ in sweep.grid)
