"""The report of a sensitivity study (``report --study NAME``): interceptions and modelled
reasoning time against each degradation level with 95% CIs (sensitivity_noise.png,
sensitivity_missing.png), and a table of every level with its paired test against level 0."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from delibctl.report.canvas import save_png
from delibctl.report.figures import report_figure
from delibctl.report.files import write_report_folder
from delibctl.report.markdown import config_md, figures_md, md_table, ms_cell, p_cell, pct_cell
from delibctl.report.subjects import fit, verdict_of

SENSITIVITY_COLUMNS = ("degradation", "profile entries", "runs", "interceptions % (95% CI)",
                       "reasoning ms / 100 trials (95% CI)", "vs level 0: interceptions", "vs level 0: time")
AXIS_TITLES = {"noise": "noise on every Q", "missing": "class entries removed"}
AXIS_LABELS = {"noise": "noise on Q: standard deviation (m)", "missing": "class entries removed (fraction)"}


def _test_cells(item: dict[str, Any]) -> tuple[str, str]:
    t = item.get("against_level_0")
    if item["level"] == 0:
        return "(level 0)", "(level 0)"
    if t is None:
        return "-", "-"
    ci = t.get("interceptions_diff_ci")
    diff = f"{t['interceptions_diff_pct']:+.1f} pts" + (f" ({ci['low']:+.1f} to {ci['high']:+.1f})" if ci else "")
    ratio = "-" if not math.isfinite(t["time_ratio"]) else f"{t['time_ratio']:.2f}x"
    return (f"{diff}, p {p_cell(t['interceptions_p'])}: {verdict_of(t['interceptions_p'])}",
            f"{ratio}, p {p_cell(t['time_p'])}: {verdict_of(t['time_p'])}")


def sensitivity_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = []
    for axis, items in summary["axes"].items():
        for item in items:
            label = f"{axis} {item['level']:g}" + (" (the set itself)" if item["level"] == 0 else "")
            entries = "-" if item["entries"] is None else str(item["entries"])
            if not item["recorded"]:
                rows.append((label, entries, "not run yet", "-", "-", "-", "-"))
                continue
            rows.append((label, entries, str(item["runs"]), pct_cell(item["interceptions_pct"]),
                         ms_cell(item["reasoning_ms_per_100"]), *_test_cells(item)))
    return rows


MEASURES = (("interceptions_pct", "interceptions (% of trials)", "interceptions_p"),
            ("reasoning_ms_per_100", "modelled reasoning ms / 100 trials", "time_p"))


def axis_figure(summary: dict[str, Any], axis: str) -> Any:
    """Two panels against the axis's levels: interceptions and reasoning time, mean and 95% CI
    over runs; a star marks a level that differs from level 0 (two-sided paired t, 5%)."""
    from delibctl.report.figures import say_empty

    fig, left = report_figure((0.1, 0.14, 0.45, 0.88))
    right = fig.add_axes((0.6, 0.14, 0.37, 0.74))
    items = [i for i in summary["axes"][axis] if i["recorded"]]
    for ax, (measure, label, p_key) in zip((left, right), MEASURES):
        if not items:
            say_empty(ax, "no level\nrecorded yet")
            continue
        xs = [i["level"] for i in items]
        ivs = [i[measure] for i in items]
        ax.errorbar(xs, [v["mean"] for v in ivs], yerr=[[v["mean"] - v["low"] for v in ivs],
                                                        [v["high"] - v["mean"] for v in ivs]],
                    marker="o", capsize=3, lw=1, color="tab:blue" if p_key == "interceptions_p" else "tab:orange")
        for x, v, item in zip(xs, ivs, items):
            p = (item.get("against_level_0") or {}).get(p_key)
            if p is not None and math.isfinite(p) and p < 0.05:
                ax.annotate("*", (x, v["high"]), textcoords="offset points", xytext=(0, 2), ha="center", fontsize=11)
        if measure == "interceptions_pct":
            ax.set_ylim(0, 105)
        else:
            from matplotlib.ticker import FuncFormatter

            ax.set_ylim(bottom=0, top=max(v["high"] for v in ivs) * 1.15 or 1.0)
            ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:,.0f}"))
        ax.set_xticks(xs, [f"{x:g}" for x in xs])
        ax.set_xlabel(AXIS_LABELS[axis], fontsize=8)
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
    # Two lines, the second fixed: what was degraded, then how to read it (one line ran off the
    # canvas with an ordinary set name; wrap=True still breaks a very long name).
    fig.suptitle(f"{summary['selector']} on profiles {summary['profile_set']!r}, {AXIS_TITLES[axis]}\n"
                 "95% CI over runs; * differs from level 0", fontsize=9, wrap=True)
    fit(fig, right)
    return fit(fig, left)


def build_sensitivity_report(summary: dict[str, Any], out: Path) -> None:
    figures = {}
    for axis in summary["axes"]:
        name = f"sensitivity_{axis}.png"
        save_png(axis_figure(summary, axis), out / name)
        figures[name] = f"interceptions and reasoning time against {AXIS_LABELS[axis]}, 95% CI over runs"
    rule = summary["rule"]
    lines = [f"# delibctl sensitivity `{summary['sensitivity']}`", "",
             f"delibctl {summary['version']}. The `{summary['selector']}` selector (rule `{rule['name']}`, tolerance "
             f"{rule['tolerance']:g} m) on degraded copies of the profile set `{summary['profile_set']}`: Gaussian "
             "noise of each standard deviation added to every Q (clipped at 0, as an error is never negative), and "
             "each fraction of the class entries removed at random (the pooled fallback is computed from what "
             "remains; with nothing known the default arm decides). Level 0 is the set itself. Every level plays "
             f"the same scenes ({summary['runs_planned']} runs x {summary['trials_per_run']} trials, seed "
             f"{summary['seed']}), so each is compared with level 0 by a two-sided paired t-test over runs at 5% "
             "(no direction was claimed in advance). Means over runs with t-based 95% intervals clipped to what "
             "can happen; each level is an evaluate batch of its own (`delibctl report --study BATCH`).", ""]
    lines += md_table(SENSITIVITY_COLUMNS, sensitivity_rows(summary))
    lines += [""] + figures_md(figures)
    lines += ["## Levels", ""]
    lines += md_table(("degradation", "profile set", "evaluate batch"),
                       [(f"{axis} {i['level']:g}", f"`{i['profile_set']}`", f"`{i['batch']}`")
                        for axis, items in summary["axes"].items() for i in items])
    lines += [""] + config_md(summary["config"])
    write_report_folder(out, summary, "\n".join(lines), f"delibctl sensitivity {summary['sensitivity']}")
