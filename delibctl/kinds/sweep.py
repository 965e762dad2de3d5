"""A sweep: one study (or group) per point of a grid of settings (experiments/sweep.py)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.kinds.base import StudyKind, Table, Where

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class SweepKind(StudyKind):
    name = "sweep"
    help = "a sweep over settings"

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        from delibctl.experiments.sweep import Sweep, sweep_summary

        return sweep_summary(store, Sweep.from_dict(info.name, info.config))

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        from delibctl.experiments.sweep import Sweep

        sweep = Sweep.from_dict(info.name, info.config)
        return f"{len(sweep.points)} points of " + " x ".join(k for k, _ in sweep.grid)

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.sweep import build_sweep_report

        build_sweep_report(summary, out)
        return summary

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        from delibctl.report.sweep import SWEEP_COLUMNS, sweep_rows

        return [Table(f"sweep {summary['sweep']}", SWEEP_COLUMNS, sweep_rows(summary))]
