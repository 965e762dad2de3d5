"""The paper's study (``reproduce``) and a group of its replicates, as study kinds."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.kinds.base import StudyKind, Table, Where

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo

# What --json prints of a study's summary (``replicates`` only for a group).
JSON_KEYS = ("study", "experiment2", "ceiling", "virtual_best", "comparisons", "claims", "replicates", "robustness",
             "decomposition", "tuning_seeds_used", "legacy")


def study_tables(summary: dict[str, Any]) -> list[Table]:
    """Experiment 2 (each replicate's, then pooled) and the claims: what ``reproduce`` prints."""
    from delibctl.report.tables import (
        CLAIM_COLUMNS,
        EXPERIMENT2_COLUMNS,
        claim_cells,
        experiment2_rows,
        part_caption,
    )

    parts = [(f"experiment 2 ({r['study']}, replicate {k})", r) for k, r in enumerate(summary.get("replicates", ()), 1)]
    pooled = f"experiment 2 ({summary['study']}{', all replicates pooled' if 'replicates' in summary else ''})"
    parts.append((pooled, summary))
    out = [Table(title, EXPERIMENT2_COLUMNS, experiment2_rows(part), part_caption(part))
           for title, part in parts]
    shown = [i for i, col in enumerate(CLAIM_COLUMNS) if col != "paper"]  # the report has the paper's side
    out.append(Table("the paper's claims" + (" (all replicates' paired runs pooled)" if "replicates" in summary else ""),
                     [CLAIM_COLUMNS[i] for i in shown], [[claim_cells(c)[i] for i in shown] for c in summary["claims"]]))
    return out


class ReproduceStudy(StudyKind):
    """Experiment 1 then experiment 2 of one config and seed (experiments/study.py)."""

    name = "study"
    help = "a reproduce study"
    figures_of = "delibctl.report.catalogue:study_figures"

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        from delibctl.experiments.summary import study_summary

        return {"kind": self.name, **study_summary(store, info.name)}

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        from delibctl.experiments.batch import stored_config

        e = stored_config(info.config["config"]).experiment
        return f"{len(e.selectors)} selectors x {e.runs} runs x {e.trials} trials, seed {e.seed}"

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.build import build_report

        computed = {k: v for k, v in summary.items() if k not in ("kind", "written")}  # study_summary's own
        return {"kind": self.name, **build_report(store, summary["study"], out, *where, summary=computed)}

    def report(self, store: ExperienceStore, info: StudyInfo, out: Path, where: Where) -> dict[str, Any]:
        from delibctl.report.build import build_report

        # build_report computes the summary itself, while its workers draw the two figures that
        # need none (computed here first, it was a serial third of the report's time).
        return {"kind": self.name, **build_report(store, info.name, out, *where)}

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        return study_tables(summary)

    def records(self, summary: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
        from delibctl.kinds.records import study_records

        return study_records(summary)

    def json_view(self, summary: dict[str, Any]) -> dict[str, Any]:
        return {k: summary[k] for k in ("kind", *JSON_KEYS) if k in summary}


class ReplicateGroup(ReproduceStudy):
    """K replicate studies of one config, each seeded from the group's seed."""

    name = "group"
    help = "a group of replicate studies"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        return f"{len(info.config.get('members', ()))} replicates"
