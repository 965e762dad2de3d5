"""A seeds study (experiments/seeds.py) as a study kind: its table, its report, its members."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.kinds.base import PlannedKind, Table

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo

SEEDS_COLUMNS = ("seed", "study", "coordinated %", "random %", "single best fixed arm %", "claims holding")
ACROSS_COLUMNS = ("claim (one-sided, paired over seeds)", "seeds", "difference, points (95% CI)", "p", "verdict")


def _num(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.1f}"


def seeds_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for r in summary["seeds"]:
        if r.get("coordinated_pct") is None:
            out.append((str(r["seed"]), r["study"], "not run yet" if not r["recorded"] else "unfinished", "-", "-", "-"))
            continue
        verdicts = list(r.get("claims", {}).values())
        sbs = f"{_num(r.get('sbs_pct'))} ({r['sbs']})" if r.get("sbs") else "-"
        out.append((str(r["seed"]), r["study"], _num(r["coordinated_pct"]), _num(r.get("random_pct")), sbs,
                    f"{sum(v == 'holds' for v in verdicts)} of {len(verdicts)}"))
    return out


def across_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for a in summary["across"]:
        d = a["difference_pct"]
        diff = "-" if d is None else f"{d['mean']:+.2f} ({d['low']:+.2f} to {d['high']:+.2f})"
        p = "-" if not math.isfinite(a["p"]) else ("<0.001" if a["p"] < 0.001 else f"{a['p']:.3f}")
        out.append((a["claim"], str(a["seeds"]), diff, p, a["verdict"]))
    return out


def build_seeds_report(summary: dict[str, Any], out: Path) -> None:
    from delibctl.report.files import write_report_folder
    from delibctl.report.markdown import config_md, md_table

    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# delibctl seeds study `{summary['study']}`", "",
             (f"The config of `{summary['of']}` re-run as a study of its own at each seed (report one with "
              "`delibctl report --study STUDY`). Each seed's single best fixed arm is chosen in hindsight on that "
              "seed's own runs, which favours it. Across seeds each seed is one paired value (its mean over runs)."),
             ""]
    lines += md_table(SEEDS_COLUMNS, seeds_rows(summary)) + [""]
    lines += md_table(ACROSS_COLUMNS, across_rows(summary)) + [""] + config_md(summary["config"])
    write_report_folder(out, summary, "\n".join(lines), f"delibctl seeds {summary['study']}")


class SeedsKind(PlannedKind):
    name = "seeds"
    help = "a study re-run at a list of seeds"
    plan = "delibctl.experiments.seeds:Seeds"
    summariser = "delibctl.experiments.seeds:seeds_summary"
    builder = "delibctl.kinds.seeds:build_seeds_report"
    columns, rows = "delibctl.kinds.seeds:SEEDS_COLUMNS", "delibctl.kinds.seeds:seeds_rows"
    title = "seeds study {study} (of {of})"

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        seeds = info.config.get("seeds", [])
        return f"{info.config.get('study')!r} at {len(seeds)} seeds ({', '.join(map(str, seeds[:6]))}{', ...' if len(seeds) > 6 else ''})"

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        return [*super().tables(summary), Table("across seeds", ACROSS_COLUMNS, across_rows(summary))]
