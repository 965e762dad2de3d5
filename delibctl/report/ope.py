"""The report of an off-policy evaluation: the estimates beside the on-policy run.

Its table's rows are also what ``delibctl ope`` prints (cli/ope.py imports them from here).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from delibctl.experiments.ope import ESTIMATORS
from delibctl.report.canvas import save_png
from delibctl.report.figures import report_figure
from delibctl.report.files import write_report_folder
from delibctl.report.markdown import figures_md, md_table
from delibctl.report.subjects import fit

MEASURE_LABELS = {"error_m": "prediction error per cycle (m)", "modelled_ms": "modelled reasoning ms per cycle",
                  "utility": "utility per cycle"}
# The estimates a result may hold, in the order shown: the estimators, then the exact value where
# the log scored every arm (experiments/ope.py's evaluate).
ESTIMATES = (*ESTIMATORS, "full information")
COLUMNS = ("estimate", "error (m) [95% CI]", "reasoning ms per cycle [95% CI]", "utility [95% CI]")


def _cell(iv: dict[str, float], fmt: str) -> str:
    if not math.isfinite(iv["mean"]):
        return "-"
    return f"{iv['mean']:{fmt}} [{iv['low']:{fmt}}, {iv['high']:{fmt}}]"


def rows(result: dict[str, Any]) -> list[tuple[str, ...]]:
    """One row of COLUMNS per estimate the result holds, then the on-policy run's if it was run."""
    names = [n for n in ESTIMATES if n in result["error_m"]]
    out: list[tuple[str, ...]] = [
        (n, _cell(result["error_m"][n], ".4f"), _cell(result["modelled_ms"][n], ".1f"), _cell(result["utility"][n], ".4f"))
        for n in names]
    own = result.get("on_policy")
    if own and "error_m" in own:
        out.append((f"on-policy run ({own['batch']})", _cell(own["error_m"], ".4f"), _cell(own["modelled_ms"], ".1f"),
                    _cell(own["utility"], ".4f")))
    return out


def _points(result: dict[str, Any], measure: str) -> list[tuple[str, dict[str, float]]]:
    out = [(n, result[measure][n]) for n in ESTIMATES if n in result[measure]]
    own = result.get("on_policy")
    if own and measure in own:
        out.append(("on-policy run", own[measure]))
    return out


def ope_figure(result: dict[str, Any], measure: str) -> Any:
    fig, ax = report_figure((0.28, 0.14, 0.97, 0.88))
    points = _points(result, measure)
    for k, (name, iv) in enumerate(points):
        if not math.isfinite(iv["mean"]):
            continue
        own = name == "on-policy run"
        ax.errorbar([iv["mean"]], [k], xerr=[[iv["mean"] - iv["low"]], [iv["high"] - iv["mean"]]], fmt="s" if own else "o",
                    color="black" if own else f"C{k}", capsize=4, lw=1.2)
    ax.set_yticks(range(len(points)), [n for n, _ in points], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(MEASURE_LABELS[measure] + " (95% bootstrap CI over trials)", fontsize=8)
    ax.set_title(f"{result['selector']} from the log of {result['logged_by']}", fontsize=10)
    return fit(fig, ax)


def build_ope_report(result: dict[str, Any], out: Path) -> None:
    figures = {}
    for measure in ("error_m", "utility"):
        name = f"ope_{measure}.png"
        save_png(ope_figure(result, measure), out / name)
        figures[name] = f"{MEASURE_LABELS[measure]}: the off-policy estimates beside the on-policy run"
    lines = [f"# Off-policy evaluation of `{result['selector']}` from `{result['log']}`", "",
             f"The log was made by `{result['logged_by']}`: {result['cycles']} acting cycles in {result['trials']} "
             f"trials; effective sample size {result['effective_sample_size']:.0f}; the target's arm had a nonzero "
             f"probability on {100 * result['matched_share']:.0f}% of them. The target is the selector as it stands "
             "before it acts (a learning policy frozen at its start). Utility = -(error + "
             f"{result['lambda_m_per_ms']:.3g} x ms).", "",
             "The estimates are of the value on the log's own situations; the on-policy run is the selector acting "
             "on the same scenes, where its own choices change what the goalie then sees, so the two agree only as "
             "far as that shift is small. Where every arm was scored (full information), that row is the exact "
             "value the estimators estimate.", ""]
    lines += md_table(COLUMNS, rows(result))
    lines += [""] + figures_md(figures)
    write_report_folder(out, result, "\n".join(lines), f"delibctl ope {result['selector']}")
