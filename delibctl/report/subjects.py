"""The report folder of one's own batches (train, evaluate) and of several subjects side by
side (``report --study A --study B``): figures, report.md, report.html and summary.json.

A reproduce study's own report is ``build.build_report``; this module covers the rest, with
the same tables (``experiment2_rows``) and the same HTML page.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.report.build import pooled_choices
from delibctl.report.canvas import save_png
from delibctl.report.figures import LEGEND_SIZE, draw_figure, report_figure, say_empty
from delibctl.report.files import write_report_folder
from delibctl.report.markdown import config_md, figure_md, figures_md, md_table, p_cell, pct_cell, written_md
from delibctl.report.tables import (
    EXPERIMENT2_COLUMNS,
    experiment2_caption,
    experiment2_rows,
    goal_bound_count,
    part_caption,
)

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# Margins of the figures whose legend sits between the title and the axes: legends never sit on data.
BARS_BELOW_TITLE = (0.12, 0.25, 0.97, 0.80)
MARKERS = "osD^vP*X"


LEGEND_BELOW_TITLE = (0.1, 0.13, 0.97, 0.70)


LEGEND_CHARS = 75  # of a 9-point legend across the 6.4 in canvas, with a margin


def legend_columns(labels: list[str], most: int = 3) -> int:
    """How many columns a legend of ``labels`` above the axes can have and stay on the canvas."""
    widest = max((len(t) for t in labels), default=1) + 6  # the handle and the space between columns
    return max(1, min(most, len(labels), LEGEND_CHARS // widest))


def legend_above(ax: Any, ncol: int, **kwargs: Any) -> None:
    """The legend between the title and the axes, in rows of ``ncol`` at a readable 8 points:
    off the data, and taking no width from the plot."""
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=max(1, ncol), fontsize=LEGEND_SIZE, frameon=False,
              borderaxespad=0.2, columnspacing=1.2, handlelength=2.2, **kwargs)


def fit(fig: Any, ax: Any, pad_px: float = 3.0, top_pad_px: float = 10.0) -> Any:
    """Move the axes' edges in until everything drawn around them (tick labels, axis labels,
    title, a legend beside them) lies on the canvas: measured on the drawn figure, so long
    subject names or large numbers are never cut. The only axes of a figure also grows up into
    the room the top margin leaves spare, to ``top_pad_px`` below the edge (the margin is made
    for a title over several rows of legend; with one row, it was a band of white); axes beside
    others keep it, so that they stay aligned. Returns ``fig``."""
    alone = len(fig.axes) == 1
    for _ in range(3):  # a legend anchored to the axes moves with them: settle in a few steps
        fig.canvas.draw()
        tight = ax.get_tightbbox(fig.canvas.get_renderer())
        w, h = fig.bbox.width, fig.bbox.height
        top = tight.y1 - (h - top_pad_px) if alone else 0.0  # negative: room to spare above
        over = (max(0.0, pad_px - tight.x0), max(0.0, pad_px - tight.y0),
                max(0.0, tight.x1 - (w - pad_px)), max(top, tight.y1 - (h - pad_px)))
        if all(abs(o) < 1.0 for o in over):
            break
        pos = ax.get_position()
        x0, y0 = pos.x0 + over[0] / w, pos.y0 + over[1] / h
        x1, y1 = pos.x1 - over[2] / w, pos.y1 - over[3] / h
        ax.set_position([x0, y0, max(0.05, x1 - x0), max(0.05, y1 - y0)])
    return fig


def verdict_of(p: float | None) -> str:
    """What a two-sided test at 5% says of a difference (no direction was claimed in advance)."""
    if p is None or not math.isfinite(p):
        return "not tested (fewer than 2 runs a side)"
    return "differs (p < 0.05)" if p < 0.05 else "no significant difference"


# --------------------------------------------------------------------------- figures

def runs_figure(summary: dict[str, Any]) -> Any:
    """An evaluate batch: interceptions per run, with the mean and its 95% interval."""
    fig, ax = report_figure((0.12, 0.13, 0.97, 0.9))
    runs = summary["per_run"]
    if not runs:
        say_empty(ax, "no trial recorded yet")
    else:
        iv = summary["experiment2"][summary["selector"]]["interceptions_pct"]
        from delibctl.report.figures import selector_colour

        ax.bar([str(r["run"]) for r in runs], [r["interceptions_pct"] for r in runs],
               color=selector_colour(summary["selector"], {summary["selector"]}))
        ax.axhline(iv["mean"], color="black", lw=1)
        ax.axhspan(iv["low"], iv["high"], color="grey", alpha=0.25, lw=0, zorder=0)
        ax.set_ylim(0, 100)
        ax.set_xlabel("run")
        ax.set_ylabel("interceptions (% of trials)")
        if len(runs) > 20:
            ax.set_xticks(ax.get_xticks()[:: math.ceil(len(runs) / 20)])
    ax.set_title(f"{summary['selector']}: interceptions per run (line: mean, band: 95% CI)", fontsize=9)
    return fit(fig, ax)


# The learning curve: colour is the process, line style the budget (shallowest solid).
PROCESS_COLOURS = {"binary": "tab:blue", "qualitative": "tab:green", "quantitative": "tab:purple"}
BUDGET_STYLES = ("-", "--", ":", "-.")


def learning_curve_figure(curves: dict[str, list[dict[str, Any]]]) -> Any:
    """Mean prediction error per arm through training: colour the process, line style its
    budget (a comparison: marker the subject); a band of the 95% interval over the stretch's
    trials for each process's first budget (the solid line: a band per arm hides them all)."""
    from matplotlib.lines import Line2D

    drawn: dict[str, list[Any]] = {}  # process -> its lines' legend handles
    fig, ax = report_figure(LEGEND_BELOW_TITLE)
    for k, (name, curve) in enumerate(curves.items()):
        arms = sorted({(c["process"], c["budget_ms"]) for c in curve})
        for process, budget in arms:
            points = [c for c in curve if (c["process"], c["budget_ms"]) == (process, budget)]
            rank = [b for p, b in arms if p == process].index(budget)
            colour = PROCESS_COLOURS.get(process, f"C{(len(PROCESS_COLOURS) + len(drawn)) % 10}")
            xs = [c["trials_done"] for c in points]
            (line,) = ax.plot(xs, [c["mean_error_m"] for c in points], marker=MARKERS[k % len(MARKERS)], ms=3,
                              ls=BUDGET_STYLES[rank % len(BUDGET_STYLES)], color=colour, lw=1.4,
                              label=f"{process} {budget:g} ms" + (f" ({name})" if len(curves) > 1 else ""))
            drawn.setdefault(process, []).append(line)
            if rank == 0 and all(c.get("low_m") is not None for c in points):
                ax.fill_between(xs, [min(c["low_m"], c["mean_error_m"]) for c in points],
                                [max(c["high_m"], c["mean_error_m"]) for c in points], color=colour, alpha=0.15,
                                lw=0, gid="band")
    rows = max((len(v) for v in drawn.values()), default=0)
    if not drawn:
        say_empty(ax, "no training sample recorded yet")
    else:
        ax.set_xlabel("training trials done")
        ax.set_ylabel("mean prediction error (m)")
        ax.set_ylim(bottom=0)
        # One column per process (the legend fills column by column), its budgets down it.
        blank = Line2D([], [], ls="", label=" ")
        handles = [h for lines in drawn.values() for h in [*lines, *[blank] * (rows - len(lines))]]
        ncol = legend_columns([str(h.get_label()) for h in handles], most=len(drawn))
        if ncol < len(drawn):  # long subject names: fewer columns, so no longer one per process
            handles = [h for lines in drawn.values() for h in lines]
            rows = -(-len(handles) // ncol)
        ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=ncol, fontsize=LEGEND_SIZE,
                  frameon=False, borderaxespad=0.2, columnspacing=1.5, handlelength=2.6)
    ax.set_title("training: each arm's mean error (band: 95% interval, solid lines)", fontsize=9, pad=8 + 13 * rows)
    return fit(fig, ax)


NO_EXPERIMENT2 = "none of these has experiment-2 trials (train batches only)"


def _plotted(comparison: dict[str, Any]) -> tuple[list[dict[str, Any]], list[str], list[str]]:
    """A comparison's experiment-2 rows, the subjects that have any, and their selectors."""
    rows = comparison["experiment2"]
    subjects = [s["name"] for s in comparison["subjects"] if any(r["subject"] == s["name"] for r in rows)]
    return rows, subjects, list(dict.fromkeys(r["selector"] for r in rows))


# The subjects' colours in a comparison: never the coordinator's orange, which marks its group.
SUBJECT_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:cyan", "tab:olive", "tab:pink", "tab:grey")


def comparison_bars_figure(comparison: dict[str, Any], key: str, label: str) -> Any:
    """Every selector's mean and 95% interval, one bar per subject that has it, each group
    centred on its selector; the coordinator's group stands apart (orange edges and name)."""
    import numpy as np

    from delibctl.report.figures import COORDINATOR

    fig, ax = report_figure(BARS_BELOW_TITLE)
    rows, subjects, selectors = _plotted(comparison)
    if not rows:
        say_empty(ax, NO_EXPERIMENT2)
    else:
        got = {(r["subject"], r["selector"]): r[key] for r in rows}
        width = 0.8 / max(sum((n, s) in got for n in subjects) for s in selectors)
        x = np.arange(len(selectors))
        for k, name in enumerate(subjects):
            xs, ivs, edges = [], [], []
            for i, sel in enumerate(selectors):
                if (name, sel) in got:
                    here = [n for n in subjects if (n, sel) in got]  # only the bars that exist, centred
                    xs.append(x[i] + (here.index(name) - (len(here) - 1) / 2) * width)
                    ivs.append(got[(name, sel)])
                    edges.append(COORDINATOR if sel == "coordinated" else "none")
            ax.bar(xs, [iv["mean"] for iv in ivs], width * 0.95, color=SUBJECT_COLOURS[k % len(SUBJECT_COLOURS)],
                   label=name, edgecolor=edges, linewidth=2.5,
                   yerr=[[iv["mean"] - iv["low"] for iv in ivs], [iv["high"] - iv["mean"] for iv in ivs]], capsize=2)
        ax.set_xticks(x, selectors, rotation=30, ha="right")
        for tick in ax.get_xticklabels():
            if tick.get_text() == "coordinated":
                tick.set(color=COORDINATOR, fontweight="bold")
        ax.set_ylabel(label)
        if key == "interceptions_pct":
            ax.set_ylim(0, 100)
        else:
            ax.set_ylim(bottom=0)
            from matplotlib.ticker import FuncFormatter

            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))
        from matplotlib.patches import Patch

        legend_above(ax, ncol=legend_columns(subjects),
                     handles=[Patch(color=SUBJECT_COLOURS[k % len(SUBJECT_COLOURS)], label=n) for k, n in enumerate(subjects)])
    legend_rows = -(-len(subjects) // legend_columns(subjects)) if subjects else 0
    ax.set_title(f"{label}: mean and 95% interval over runs", fontsize=9, pad=8 + 13 * legend_rows)
    return fit(fig, ax)


def comparison_tradeoff_figure(comparison: dict[str, Any]) -> Any:
    """Interceptions against reasoning time: colour is the selector (the coordinator orange, as
    in every figure), marker the subject."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    from delibctl.report.figures import COORDINATOR

    fig, ax = report_figure(LEGEND_BELOW_TITLE)
    rows, subjects, selectors = _plotted(comparison)
    others = [s for s in selectors if s != "coordinated"]
    colour = {s: COORDINATOR if s == "coordinated" else SUBJECT_COLOURS[others.index(s) % len(SUBJECT_COLOURS)]
              for s in selectors}
    if not rows:
        say_empty(ax, NO_EXPERIMENT2)
    else:
        for r in rows:
            x, y = r["reasoning_ms_per_100"], r["interceptions_pct"]
            c = colour[r["selector"]]
            ax.errorbar([x["mean"]], [y["mean"]], xerr=[[x["mean"] - x["low"]], [x["high"] - x["mean"]]],
                        yerr=[[y["mean"] - y["low"]], [y["high"] - y["mean"]]], fmt=MARKERS[subjects.index(r["subject"]) % 8],
                        color=c, ecolor=c, elinewidth=0.8, ms=7)
        handles = [Line2D([], [], ls="", marker="o", color=colour[s], label=s) for s in selectors]
        handles += [Line2D([], [], ls="", marker=MARKERS[i % 8], color="grey", label=s) for i, s in enumerate(subjects)]
        legend_above(ax, ncol=legend_columns([*selectors, *subjects]), handles=handles)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))
        ax.xaxis.set_major_locator(MaxNLocator(4))  # numbers like 160,000 need the room
        ax.set_xlim(left=max(ax.get_xlim()[0], 0.0))
        ax.set_ylim(max(ax.get_ylim()[0], 0.0), min(ax.get_ylim()[1], 100.0))
        ax.set_xlabel("modelled reasoning ms per 100 trials")
        ax.set_ylabel("interceptions (% of trials)")
    entries = [*selectors, *subjects]
    ax.set_title("interceptions vs reasoning time (95% intervals; colour: selector, marker: subject)", fontsize=9,
                 pad=8 + 13 * max(1, -(-len(entries) // legend_columns(entries))))
    return fit(fig, ax)


def comparison_rms_figure(comparison: dict[str, Any]) -> Any:
    """Figure 10 of every study compared, overlaid: RMS pooled over budgets per process."""
    fig, ax = report_figure(LEGEND_BELOW_TITLE)
    styles = ("-", "--", ":", "-.")
    drawn = 0
    for k, (name, blocks) in enumerate(comparison["experiment1"].items()):
        per: dict[str, dict[int, list[tuple[float, int]]]] = {}
        for b in blocks:
            if b["samples"]:
                per.setdefault(b["process"], {}).setdefault(b["trials_done"], []).append((b["rms"], b["samples"]))
        for i, (process, at) in enumerate(sorted(per.items())):
            xs = sorted(at)
            ys = [math.sqrt(sum(r * r * n for r, n in at[x]) / sum(n for _, n in at[x])) for x in xs]
            ax.plot(xs, ys, marker="o", ms=3, ls=styles[k % len(styles)], color=f"C{i}", label=f"{process} ({name})")
            drawn += 1
    if not drawn:
        say_empty(ax, "no checkpoint scored yet")
    else:
        ax.set_xlabel("training trials done")
        ax.set_ylabel("RMS of Q against held-out error (m)")
    labels = [str(h.get_label()) for h in ax.get_lines()]
    ncol = legend_columns(labels) if labels else 1
    if labels:
        legend_above(ax, ncol=ncol)
    ax.set_title("experiment 1 compared (Figure 10)", fontsize=9, pad=8 + 13 * -(-len(labels) // ncol))
    return fit(fig, ax)


# --------------------------------------------------------------------------- report folders

def build_evaluate_report(store: ExperienceStore, summary: dict[str, Any], out: Path) -> None:
    figures = {"runs.png": f"interceptions per run of {summary['selector']}"}
    save_png(runs_figure(summary), out / "runs.png")
    if summary["selector"] == "coordinated":
        figures["choices_heatmap.png"] = "which arm the coordinator chose per problem class"
        draw_figure(out, ("choices_heatmap.png", pooled_choices(store, [summary["study"]])))
    rule = summary.get("rule")
    lines = [f"# delibctl evaluate batch `{summary['study']}`", "",
             f"delibctl {summary['version']}. Selector `{summary['selector']}`, "
             f"{len(summary['per_run'])} of {summary['runs_planned']} runs recorded, {summary['trials_per_run']} trials "
             f"each, study seed {summary['config']['experiment']['seed']}."
             + (f" Profile set `{summary['profile_set']}`" + (" (learnt into)" if summary["learn"] else " (read only)") + "."
                if summary["profile_set"] else "")
             + (f" Rule `{rule['name']}` (tolerance {rule['tolerance']:g} m)." if rule else ""), "",
             "Means over runs with t-based 95% intervals clipped to what can happen.", "", *written_md(summary)]
    lines += md_table(EXPERIMENT2_COLUMNS, experiment2_rows(summary))
    lines += ["", part_caption(summary) + "."]
    lines += ["", "## Runs", ""]
    lines += md_table(("run", "interceptions %"), [(str(r["run"]), f"{r['interceptions_pct']:.1f}") for r in summary["per_run"]])
    lines += [""] + figure_md("runs.png", figures["runs.png"])
    if "choices_heatmap.png" in figures:
        lines += ["## The coordinator's choices", ""] + figure_md("choices_heatmap.png", figures["choices_heatmap.png"])
    lines += config_md(summary["config"])
    write_report_folder(out, summary, "\n".join(lines), f"delibctl evaluate batch {summary['study']}")


TRAIN_COLUMNS = ("process", "trials", "interceptions % (exact 95% CI)", "goals", "reasoning ms / 100 trials")


def train_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    return [(t["process"], f"{t['trials']} of {t['planned']}", pct_cell(t["interceptions_pct"]), str(t["goals"]),
             "-" if not math.isfinite(t["reasoning_ms_per_100"]) else f"{t['reasoning_ms_per_100']:,.0f}")
            for t in summary["training"]]


def build_train_report(summary: dict[str, Any], out: Path) -> None:
    figures = {"learning_curve.png": "each arm's mean prediction error through training"}
    save_png(learning_curve_figure({summary["study"]: summary["learning_curve"]}), out / "learning_curve.png")
    lines = [f"# delibctl train batch `{summary['study']}`", "",
             f"delibctl {summary['version']}. Learnt into profile set `{summary['profile_set']}` "
             f"(`delibctl profiles show {summary['profile_set']}`), study seed {summary['config']['experiment']['seed']}. "
             "A training run is one run per process, so its interval is over trials (exact binomial), not runs.", "",
             *written_md(summary)]
    lines += md_table(TRAIN_COLUMNS, train_rows(summary))
    lines += ["", "## Learning curve", "",
              "Mean error of each arm's predictions (every budget is scored each cycle) in six equal stretches of "
              "training: the experience each Q is learnt from. Held-out scoring (Figure 10) needs the validation "
              "trials a reproduce study runs.", ""]
    lines += md_table(("process", "budget ms", "trials done", "mean error (m)", "samples"), [
        (c["process"], f"{c['budget_ms']:g}", str(c["trials_done"]), f"{c['mean_error_m']:.4f}", str(c["samples"]))
        for c in summary["learning_curve"]])
    lines += [""] + figures_md(figures) + config_md(summary["config"])  # the curve right after its table
    write_report_folder(out, summary, "\n".join(lines), f"delibctl train batch {summary['study']}")


COMPARISON_COLUMNS = ("subject: selector", *EXPERIMENT2_COLUMNS[1:])
TEST_COLUMNS = ("a vs b", "interceptions a - b (points)", "p", "reasoning time a / b", "p (time)", "test", "verdicts")


def comparison_rows(comparison: dict[str, Any]) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = []
    for part in comparison["subjects"]:
        mine = {r["selector"]: r for r in comparison["experiment2"] if r["subject"] == part["name"]}
        if mine:
            for row in experiment2_rows({"experiment2": mine, "ceiling": comparison["ceilings"].get(part["name"])}):
                rows.append((f"{part['name']}: {row[0]}", *row[1:]))
    return rows


def comparison_caption(comparison: dict[str, Any]) -> str:
    """What the side-by-side table's counts mean, with each subject's goal-bound trials."""
    counts = {}
    for part in comparison["subjects"]:
        mine = {r["selector"]: r for r in comparison["experiment2"] if r["subject"] == part["name"]}
        if mine:
            counts[part["name"]] = goal_bound_count({"experiment2": mine})
    return experiment2_caption(counts)


def tests_rows(comparison: dict[str, Any]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for t in comparison["tests"]:
        ci = t.get("interceptions_diff_ci")
        diff = f"{t['interceptions_diff_pct']:+.1f}" + (f" ({ci['low']:+.1f} to {ci['high']:+.1f})" if ci else "")
        ratio = "-" if not math.isfinite(t["time_ratio"]) else f"{t['time_ratio']:.2f}x"
        out.append((f"{t['a']}: {t['a_selector']} vs {t['b']}: {t['b_selector']}", diff, p_cell(t["interceptions_p"]),
                    ratio, p_cell(t["time_p"]), f"{t['test']}, {t['paired_runs']} paired runs",
                    f"interceptions: {verdict_of(t['interceptions_p'])}; time: {verdict_of(t['time_p'])}"))
    return out


def build_comparison_report(comparison: dict[str, Any], out: Path) -> None:
    figures = {"comparison_interceptions.png": "interceptions per selector, subjects side by side (95% CI)",
               "comparison_reasoning_time.png": "modelled reasoning time per 100 trials, subjects side by side (95% CI)",
               "comparison_tradeoff.png": "interceptions vs reasoning time, every subject's selectors"}
    save_png(comparison_bars_figure(comparison, "interceptions_pct", "interceptions (% of trials)"),
          out / "comparison_interceptions.png")
    save_png(comparison_bars_figure(comparison, "reasoning_ms_per_100", "reasoning ms / 100 trials"),
          out / "comparison_reasoning_time.png")
    save_png(comparison_tradeoff_figure(comparison), out / "comparison_tradeoff.png")
    if comparison["experiment1"]:
        figures["comparison_rms.png"] = "experiment 1 (Figure 10) of the studies, overlaid"
        save_png(comparison_rms_figure(comparison), out / "comparison_rms.png")
    if comparison["learning_curves"]:
        figures["learning_curve.png"] = "the train batches' learning curves, overlaid"
        save_png(learning_curve_figure(comparison["learning_curves"]), out / "learning_curve.png")
    names = ", ".join(f"`{s['name']}` ({s['kind']}, seed {s['seed']})" for s in comparison["subjects"])
    lines = ["# delibctl comparison", "", f"delibctl {comparison['version']}. Side by side: {names}.", "",
             "## Experiment 2", "", "Every selector of every subject: means over its runs with t-based 95% intervals.", ""]
    lines += md_table(COMPARISON_COLUMNS, comparison_rows(comparison))
    lines += ["", comparison_caption(comparison) + ".", ""]
    for name in ("comparison_interceptions.png", "comparison_reasoning_time.png", "comparison_tradeoff.png"):
        lines += figure_md(name, figures[name])
    lines += ["## Tests", "",
              "Each selector both subjects ran is compared with itself (two evaluate batches of different selectors "
              "with each other). Two-sided tests at 5% (no direction was claimed in advance): a paired t-test over "
              "the runs that played the same scenes (the same trial seeds), else Welch's unpaired t-test. The "
              "interval of the difference is given for paired runs.", ""]
    lines += md_table(TEST_COLUMNS, tests_rows(comparison))
    trains = [p for p in comparison["parts"].values() if p["kind"] == "train"]
    if trains:
        lines += ["", "## Training", ""]
        lines += md_table(("subject", *TRAIN_COLUMNS), [(p["study"], *row) for p in trains for row in train_rows(p)])
        lines += [""]
    if "learning_curve.png" in figures:
        lines += figure_md("learning_curve.png", figures["learning_curve.png"])
    if "comparison_rms.png" in figures:
        lines += ["## Experiment 1", ""] + figure_md("comparison_rms.png", figures["comparison_rms.png"])
    write_report_folder(out, comparison, "\n".join(lines), "delibctl comparison")
