"""The markdown pieces every report is made of: tables, the cells they hold (an interval, a
time, a p-value), and the figures and config sections."""

from __future__ import annotations

import json
import math
from typing import Any


def md_table(columns: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    """A markdown table's lines (a "|" inside a cell would end it: said as "/")."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)] + [
        "| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in rows]


def pct_cell(iv: dict[str, float] | None) -> str:
    """A percentage's mean and 95% interval, or "-" when there is none."""
    if iv is None or not math.isfinite(iv["mean"]):
        return "-"
    return f"{iv['mean']:.1f} ({iv['low']:.1f}-{iv['high']:.1f})"


def ms_cell(iv: dict[str, float] | None) -> str:
    """A time in ms (mean and 95% interval, to the ms), or "-" when there is none."""
    if iv is None or not math.isfinite(iv["mean"]):
        return "-"
    return f"{iv['mean']:,.0f} ({iv['low']:,.0f}-{iv['high']:,.0f})"


def p_cell(p: float | None) -> str:
    """A test's p-value, or "not tested" when there was too little to test."""
    if p is None or not math.isfinite(p):
        return "not tested"
    return "< 0.001" if p < 0.001 else f"{p:.3g}"


def figures_md(figures: dict[str, str]) -> list[str]:
    """The "Figures" section: each file of ``figures`` with its caption."""
    lines = ["## Figures", ""]
    for name, caption in figures.items():
        lines += [f"![{caption}]({name})", ""]
    return lines


def config_md(config: dict[str, Any]) -> list[str]:
    """The "Config" section: the config as indented JSON."""
    return ["## Config", "", "```json", json.dumps(config, indent=2, sort_keys=True), "```", ""]


def written_of(info: Any) -> dict[str, Any]:
    """What a researcher wrote of a batch or study (a StudyInfo): its tags and note, for a summary."""
    return {"tags": list(info.tag_labels), "note": info.note} if info is not None else {"tags": [], "note": None}


def written_md(summary: dict[str, Any]) -> list[str]:
    """The header's line of tags and note (`delibctl batches tag / note`); none when there are none."""
    written = summary.get("written") or {}
    parts = []
    if written.get("tags"):
        parts.append("Tags: " + ", ".join(f"`{t}`" for t in written["tags"]) + ".")
    if written.get("note"):
        parts.append("Note: " + " ".join(str(written["note"]).split()))
    return [" ".join(parts), ""] if parts else []
