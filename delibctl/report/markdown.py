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
