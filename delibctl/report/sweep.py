"""The report of a sweep: success and reasoning time against each swept setting, with CIs,
and a table of every point (``report --study SWEEP``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from delibctl.report.canvas import save_png
from delibctl.report.figures import report_figure
from delibctl.report.files import write_report_folder
from delibctl.report.markdown import config_md, figures_md, md_table, ms_cell, pct_cell
from delibctl.report.subjects import MARKERS, fit, legend_above, legend_columns

SWEEP_COLUMNS = ("point", "runs", "interceptions % (95% CI)", "reasoning ms / 100 trials (95% CI)", "claims holding")


def sweep_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = []
    for p in summary["points"]:
        if not p["recorded"]:
            rows.append((p["study"], "not run yet", "-", "-", "-"))
            continue
        verdicts = list(p.get("claims", {}).values())
        holding = f"{sum(v == 'holds' for v in verdicts)} of {len(verdicts)}"
        rows.append((p["study"], str(p.get("runs", 0)), pct_cell(p.get("interceptions_pct")),
                     ms_cell(p.get("reasoning_ms_per_100")), holding))
    return rows


def _positions(values: list[Any]) -> tuple[list[float], list[str] | None]:
    """Where each swept value goes on the x axis: itself if every value is a number, else its
    rank (a categorical axis, its labels the values)."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values], None
    return [float(i) for i in range(len(values))], [str(v) for v in values]


def key_figure(summary: dict[str, Any], key: str, measure: str, label: str) -> Any:
    """``measure`` (mean and CI over runs) against the swept ``key``: one line per combination of
    the other keys' values, so an interaction shows as lines that are not parallel."""

    grid = dict((k, v) for k, v in summary["grid"])
    values = grid[key]
    xs, ticks = _positions(values)
    others = [k for k in grid if k != key]
    fig, ax = report_figure((0.12, 0.14, 0.97, 0.9))
    lines: dict[tuple[Any, ...], list[tuple[float, dict[str, float]]]] = {}
    for p in summary["points"]:
        iv = p.get(measure)
        if not p["recorded"] or iv is None or not math.isfinite(iv["mean"]):
            continue
        combo = tuple(p["overrides"][k] for k in others)
        lines.setdefault(combo, []).append((xs[values.index(p["overrides"][key])], iv))
    span = (max(xs) - min(xs)) if len(xs) > 1 else 1.0
    for i, (combo, pts) in enumerate(sorted(lines.items(), key=lambda kv: repr(kv[0]))):
        pts.sort(key=lambda t: t[0])
        # Lines side by side at each value (a dodge of 1.5% of the axis), so that equal means
        # and their intervals do not hide one another.
        dodge = (i - (len(lines) - 1) / 2) * 0.015 * span
        x = [t[0] + dodge for t in pts]
        y = [t[1]["mean"] for t in pts]
        err = [[t[1]["mean"] - t[1]["low"] for t in pts], [t[1]["high"] - t[1]["mean"] for t in pts]]
        name = ", ".join(f"{k.split('.')[1]}={v}" for k, v in zip(others, combo)) or "all points"
        ax.errorbar(x, y, yerr=err, marker=MARKERS[i % len(MARKERS)], capsize=3, lw=1, label=name)
    if not lines:
        from delibctl.report.figures import say_empty

        say_empty(ax, "no point of the sweep is recorded yet")
    ax.set_xticks(xs, ticks if ticks is not None else [f"{v:g}" for v in xs])  # the swept values, nothing between
    ax.set_xlabel(key)
    ax.set_ylabel(label)
    if measure != "interceptions_pct":  # 70,000 rather than 70000, as the study's figures write it
        from matplotlib.ticker import FuncFormatter

        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))
    rows = 0
    if others and lines:
        labels = [str(h.get_label()) for h in ax.get_legend_handles_labels()[0]]
        ncol = legend_columns(labels)
        rows = -(-len(labels) // ncol)
        legend_above(ax, ncol=ncol)
    ax.set_title(f"{summary['selector']}: {label} against {key}", fontsize=10, pad=8 + 13 * rows)
    return fit(fig, ax)


MEASURES = (("interceptions_pct", "interceptions (% of trials)", "success"),
            ("reasoning_ms_per_100", "modelled reasoning ms per 100 trials", "reasoning"))


def build_sweep_report(summary: dict[str, Any], out: Path) -> None:
    figures: dict[str, str] = {}
    for key, _ in summary["grid"]:
        for measure, label, short in MEASURES:
            name = f"{short}_vs_{key.replace('.', '_')}.png"
            save_png(key_figure(summary, key, measure, label), out / name)
            figures[name] = f"{label} against {key}, 95% CI over runs"
    recorded = sum(p["recorded"] for p in summary["points"])
    grid = "; ".join(f"`{k}` = {', '.join(map(str, v))}" for k, v in summary["grid"])
    lines = [f"# delibctl sweep `{summary['sweep']}`", "",
             f"{len(summary['points'])} points ({recorded} recorded), the cartesian product of {grid}. Each point is "
             "a study of its own (report one with `delibctl report --study POINT`), all playing the same scenes. "
             f"The measures are the `{summary['selector']}` selector's, means over runs with t-based 95% intervals "
             "clipped to what can happen.", ""]
    lines += md_table(SWEEP_COLUMNS, sweep_rows(summary))
    lines += [""] + figures_md(figures) + config_md(summary["config"])
    write_report_folder(out, summary, "\n".join(lines), f"delibctl sweep {summary['sweep']}")
