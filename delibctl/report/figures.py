"""The report's figures, from values to a matplotlib Figure (Agg, no pyplot): the paper's
Figures 10-12 with this study's numbers, and the figures beyond the paper. Nothing here
reads the store; a figure with too little data to show says so in its middle.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.report.canvas import (
    COORDINATOR,
    DPI,
    FIGSIZE,
    FIXED_ARM,
    LEGEND_SIZE,
    NO_SELECTOR,
    OTHER_SELECTOR,
    arm_label,
    evaluated,
    png_data,
    report_figure,
    save_png,
    say_empty,
    selector_colour,
    selector_order,
)
from delibctl.report.heatmap import heatmap_figure
from delibctl.report.tradeoff import POINT_AREA, tradeoff_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# Read from here too: what the figures share (canvas.py) and the trade-off's point size.
__all__ = ["COORDINATOR", "DECOMPOSITION_FIGURE", "DPI", "FIGSIZE", "FIGURES", "FIXED_ARM", "LEGEND_SIZE",
           "NO_SELECTOR", "OTHER_SELECTOR", "POINT_AREA", "arm_label", "draw_figure", "figure_png", "make_figure",
           "report_figure", "save_png", "say_empty", "selector_colour", "selector_order"]


FIGURES = {
    "figure10_rms.png": "Figure 10: RMS between learnt Q and held-out error at each checkpoint "
                        "(dashed: each process's floor)",
    "figure11_success.png": "Figure 11: interceptions (% of trials) with 95% CI; the coordinator in orange, the "
                            "fixed arms in blue (hatched: the single best), dashed: the reachability ceiling (an "
                            "upper bound), dotted: the virtual best of the fixed arms (per trial, in hindsight)",
    "figure12_reasoning_time.png": "Figure 12: modelled reasoning time per 100 trials with 95% CI",
    "tradeoff.png": "Beyond the paper: interceptions versus reasoning time per selector",
    "choices_heatmap.png": "Beyond the paper: which arm the coordinator chose per problem class",
    "example_trial.png": "Beyond the paper: one coordinated trial",
}
# Drawn only for a study whose summary has a decomposition (`delibctl decompose`), in its section.
DECOMPOSITION_FIGURE = ("decomposition.png", ("Where perfect prediction's lead over always-quantitative comes from: "
                                              "each step's paired increment with its 95% interval"))
# The axes' (left, bottom, right, top) in each figure: room for the labels each one has.
# Rotated ticks ("quantitative (100 ms)"), tick labels up to 1,000,000, a title and two rows of legend under it.
BARS = (0.17, 0.27, 0.98, 0.76)
TITLE_AND_LEGEND = (0.12, 0.12, 0.97, 0.80)  # two rows of legend between the title and the axes
WATERFALL = (0.12, 0.15, 0.97, 0.91)  # two lines of level tick labels (a name, a value) and a title

def draw_figure(out: Path, figure: tuple[str, Any]) -> str:
    """Draw one figure into ``out``: (a key of FIGURES, what it shows); returns its file name.

    What it shows: the study summary for Figures 10-12 and the trade-off, the choice counts
    and the class layout for the heatmap, (world config, trial result[, title]) for the example trial;
    or a function of nothing that computes it, called here (in the worker that draws it: the
    example trial is played there, not in the process that hands the figures out).
    """
    name, _ = figure
    save_png(_drawn(figure), out / name)
    return name


def figure_png(_: None, figure: tuple[str, Any]) -> tuple[str, bytes]:
    """One figure as :func:`draw_figure` takes it, returned as PNG bytes for the caller to write:
    on a dask cluster the worker drawing it may be on another machine than the report folder."""
    return figure[0], png_data(_drawn(figure))


def _drawn(figure: tuple[str, Any]) -> Figure:
    """A figure task's figure: its data computed first where it is a function of nothing."""
    name, data = figure
    return make_figure(name, data() if callable(data) else data)


def make_figure(name: str, data: Any) -> Figure:
    """The figure ``name`` of FIGURES drawn from ``data`` (as :func:`draw_figure` takes it)."""
    if name == "figure10_rms.png":
        return _fig10(data)
    if name == "figure11_success.png":
        return _bars(data, "interceptions_pct", "interceptions (% of trials)", (0.0, 100.0))
    if name == "figure12_reasoning_time.png":
        return _bars(data, "reasoning_ms_per_100", "modelled reasoning ms per 100 trials", (0.0, None))
    if name == "tradeoff.png":
        return tradeoff_figure(data)
    if name == "choices_heatmap.png":
        return heatmap_figure(data)
    if name == DECOMPOSITION_FIGURE[0]:
        return _waterfall(data)
    if name == "example_trial.png":
        from delibctl.report.render import trial_figure

        world, result, *title = data
        return trial_figure(world, result, FIGSIZE, *title)  # the report's size; the field keeps its aspect
    raise ValueError(f"no figure named {name!r}")

def first_checkpoint(summary: dict[str, Any]) -> int:
    """Training trials before Figure 10's first checkpoint (an early one, else the first block)."""
    e = summary["config"]["experiment"]
    return min([*e.get("early_checkpoints", ()), e["block_trials"]])


FIG10 = (0.11, 0.12, 0.80, 0.83)  # a row of legend under the title; the floors' names right of the axes


def _fig10(summary: dict[str, Any]) -> Figure:
    fig, ax = report_figure(FIG10)
    ax.set_title("Experiment 1: RMS of learnt Q against held-out error", fontsize=10, pad=24)
    ax.set_xlabel("training trials done (log scale)")
    ax.set_ylabel("RMS (m)")
    per: dict[str, dict[int, list[tuple[float, float, int]]]] = {}
    for b in summary["experiment1"]:
        if b["samples"]:  # an arm with nothing scored has no RMS to pool
            at = per.setdefault(b["process"], {}).setdefault(b["trials_done"], [])
            at.append((b["rms"], b["floor"], b["samples"]))
    if not per:
        first, trained = first_checkpoint(summary), summary["config"]["experiment"]["train_trials"]
        say_empty(ax, f"no checkpoint scored yet:\ntrain for at least {first} trial{'s' * (first != 1)} "
                      f"(this study trained {trained})" if trained < first else
                      "no checkpoint scored yet:\nthe held-out validation trials are not recorded\n"
                      "(finish with delibctl reproduce --resume)")
        return fig
    handles = []
    floors: list[tuple[str, Any, float, float]] = []  # (process, colour, last x, last floor)
    for proc, blocks in sorted(per.items()):
        xs = sorted(blocks)
        rms = [math.sqrt(sum(r * r * n for r, _, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        floor = [math.sqrt(sum(f * f * n for _, f, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        line = ax.plot(xs, rms, marker="o", label=f"{proc}")[0]
        # A dash marks each checkpoint's floor, so a floor of one checkpoint is seen too.
        ax.plot(xs, floor, ls="--", marker="_", ms=10, color=line.get_color(), alpha=0.8, label=f"{proc}: floor")
        handles.append(line)
        floors.append((proc, line.get_color(), xs[-1], floor[-1]))
    _log_checkpoints(ax, sorted({x for blocks in per.values() for x in blocks}))
    _name_floors(ax, floors)
    from matplotlib.lines import Line2D

    handles.append(Line2D([], [], ls="--", color="dimgrey", label="its floor (dashed)"))
    # Above the axes, under the title, in one row: any corner of the plot may hold a curve.
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(handles), fontsize=LEGEND_SIZE,
              frameon=False, handlelength=2.0, columnspacing=1.2, borderaxespad=0.2)
    return fig


def _log_checkpoints(ax: Axes, checkpoints: list[int]) -> None:
    """A log axis: the early checkpoints (1, 3, 10 trials), where Q is still moving, get as much
    room as the blocks after them; ticks are the checkpoints themselves, thinned where close."""
    if checkpoints[0] <= 0:
        ax.set_xlabel("training trials done")
        return
    ax.set_xscale("log")
    ticks = [checkpoints[-1]]  # the end of training keeps its label
    for x in reversed(checkpoints[:-1]):
        if math.log10(ticks[0] / x) >= 0.15:  # 9-point labels at 960 px: 90 and 120 would touch
            ticks.insert(0, x)
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.minorticks_off()
    if len(checkpoints) == 1:  # one x: keep the points off the axes' edges
        ax.set_xlim(checkpoints[0] / 2, checkpoints[0] * 2)


FLOOR_LABEL_GAP_PX = 9.0 * DPI / 72  # a 7-point line of text, and a little air


def _name_floors(ax: Axes, floors: list[tuple[str, Any, float, float]]) -> None:
    """Each process's floor named right of the axes, level with its line's end; floors that
    (nearly) coincide get their names pushed apart, each with a thin line to its own level."""
    ax.get_figure().canvas.draw()  # type: ignore[union-attr]  # the limits, and so the pixels, are final
    at = sorted(((ax.transData.transform((x, f))[1], proc, colour, f) for proc, colour, x, f in floors))
    placed: list[float] = []
    for y, *_ in at:
        placed.append(max(y, placed[-1] + FLOOR_LABEL_GAP_PX) if placed else y)
    shift = max(0.0, placed[-1] - ax.bbox.y1) if placed else 0.0  # keep the top name within the axes' height
    points = 72 / ax.get_figure().dpi  # type: ignore[union-attr]
    for (y, proc, colour, f), want in zip(at, placed):
        ax.annotate(f"{proc} floor {f:.3f}", xy=(1.0, f), xycoords=("axes fraction", "data"),
                    xytext=(6, (want - shift - y) * points), textcoords="offset points", ha="left", va="center", fontsize=7,
                    color=colour, gid="floor-label", annotation_clip=False,
                    arrowprops={"arrowstyle": "-", "color": colour, "lw": 0.6, "shrinkA": 0, "shrinkB": 0})


def _bars(summary: dict[str, Any], key: str, label: str, limits: tuple[float, float | None]) -> Figure:
    """Means with their 95% intervals; the axis kept to ``limits`` (what the measure can be:
    the intervals are clipped to it already, so no bar or whisker is cut)."""
    from matplotlib.ticker import FuncFormatter

    selectors = evaluated(summary)
    ceiling = summary.get("ceiling") if key == "interceptions_pct" and selectors else None
    fig, ax = report_figure(BARS)
    ax.set_ylabel(label)
    if not selectors:
        say_empty(ax, NO_SELECTOR)
        return fig
    runs = max(s["runs"] for s in selectors.values())
    ax.set_title(f"{label}: mean and 95% interval over {runs} run{'s' if runs != 1 else ''}", fontsize=9,
                 pad=30)
    names = list(selectors)
    means = [selectors[n][key]["mean"] for n in names]
    low = [m - selectors[n][key]["low"] for n, m in zip(names, means)]
    high = [selectors[n][key]["high"] - m for n, m in zip(names, means)]
    vb = summary.get("virtual_best") or {}
    arms = set(vb.get("arm_budgets", {}))
    colours = [selector_colour(n, arms) for n in names]
    bars = ax.bar([arm_label(n, summary) for n in names], means, yerr=[low, high], capsize=4, color=colours,
                  error_kw={"ecolor": "black", "elinewidth": 1})
    if vb.get("sbs") in names:
        bars[names.index(vb["sbs"])].set_hatch("//")  # the single best fixed arm
    if ceiling is not None:
        level = ceiling["reachable_pct"]["mean"]
        ax.axhline(level, ls="--", color="tab:red", lw=1, label=f"reachability ceiling ({level:.0f}%)")
        if vb:
            level = vb["vbs_pct"]["mean"]
            ax.axhline(level, ls=":", color="tab:blue", lw=1.2, label=f"virtual best of the arms ({level:.0f}%)")

    bottom, top = limits
    ax.set_ylim(bottom, top if top is not None else max(ax.get_ylim()[1], 1.0))
    _mark_low_bars(ax, bars, means, colours)
    _colour_key(ax, names, arms, hatched=vb.get("sbs") in names)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))  # 200,000 rather than 0.2 x 1e6
    if len(ax.get_xticks()) > 8:  # many selectors (online policies added): slanted further, each ending at its bar
        for tick in ax.get_xticklabels():
            tick.set(rotation=40, ha="right", rotation_mode="anchor", fontsize=8)
    else:
        ax.tick_params(axis="x", labelrotation=30)
    return fig


def _colour_key(ax: Axes, names: list[str], arms: set[str], hatched: bool) -> None:
    """The legend above the bars: what each colour is (only those drawn), then any lines."""
    from matplotlib.patches import Patch

    kinds = {selector_colour(n, arms) for n in names}
    key = [Patch(color=c, label=label) for c, label in ((COORDINATOR, "coordinator"), (OTHER_SELECTOR, "other selectors"),
           (FIXED_ARM, "fixed arms" + (" (hatched: best)" if hatched else ""))) if c in kinds]
    lines = [line for line in ax.lines if not str(line.get_label()).startswith("_")]
    fig = ax.get_figure()
    assert fig is not None
    entries = [*key, *lines]
    ncol = 3 if len(entries) <= 3 else 2
    # Centred on the canvas, not the axes: the axes leave room on the left for the tick labels.
    ax.legend(handles=entries, loc="lower center", bbox_to_anchor=(0.5, ax.get_position().y1),
              bbox_transform=fig.transFigure, fontsize=LEGEND_SIZE, frameon=False, ncol=ncol, columnspacing=1.2,
              handlelength=1.6, borderaxespad=0.2)
    rows = -(-len(entries) // ncol)
    ax.title.set(y=1.0)
    ax.set_title(ax.get_title(), fontsize=9, pad=6 + 13 * rows)


def _mark_low_bars(ax: Axes, bars: Any, means: list[float], colours: list[str]) -> None:
    """A bar too low to see (perfect's 0 ms) gets a thick dash on the axis and its value above,
    so that it reads as a measured zero, not a missing bar."""
    top = ax.get_ylim()[1]
    for bar, mean, colour in zip(bars, means, colours):
        if mean < 0.005 * top:
            x = bar.get_x() + bar.get_width() / 2
            ax.plot([x], [0.0], marker="_", ms=14, mew=4, color=colour, clip_on=False, zorder=4, gid="low-bar")
            ax.annotate(f"{mean:,.0f}", (x, 0.0), textcoords="offset points", xytext=(0, 5), ha="center",
                        va="bottom", fontsize=8, gid="low-bar-value")


# The waterfall's x labels: short enough to sit level under their bars (the value goes below).
STEP_TICKS = {"quantitative": "quantitative", "no-delay": "+ no delay", "exact-law": "+ exact law",
              "chains-5": "+ chains of 5", "perfect": "perfect"}


def _waterfall(summary: dict[str, Any]) -> Figure:
    """The decomposition as a waterfall: always-quantitative's level, each step's increment
    floating from the level before (green up, red down), the rest likewise, perfect's level.
    Whiskers: a level's 95% interval over runs, an increment's paired 95% interval at its end.
    Each bar's value is in its x label, where it never meets a whisker or a connector."""
    table = summary.get("decomposition")
    fig, ax = report_figure(WATERFALL)
    ax.set_ylabel("interceptions (% of trials)")
    if not table or not table["runs"]:
        say_empty(ax, "no decomposition recorded yet:\nrun delibctl decompose --study NAME")
        return fig
    steps = table["steps"]
    runs = table["runs"]
    ax.set_title(f"mean over {runs} paired run{'s' if runs != 1 else ''}; whiskers: 95% intervals", fontsize=10, pad=6)
    # (label, bottom, height, interval's low and high): a level, or an increment from a level.
    bars: list[tuple[str, float, float, float, float, str]] = []
    for step in steps:
        iv, inc = step["interceptions_pct"], step["increment"]
        if inc is not None:
            d = inc["points"]
            start = iv["mean"] - d["mean"]
            name = "the rest" if step["own"] else STEP_TICKS.get(step["key"], step["key"])
            bars.append((f"{name}\n{d['mean']:+.1f}", start, d["mean"], start + d["low"], start + d["high"],
                         "tab:green" if d["mean"] >= 0 else "tab:red"))
        if step["own"]:  # a level of the study's own batch: a whole bar from 0
            bars.append((f"{STEP_TICKS.get(step['key'], step['key'])}\n{iv['mean']:.1f}%", 0.0, iv["mean"],
                         iv["low"], iv["high"], "tab:blue"))
    xs = list(range(len(bars)))
    ax.bar(xs, [b[2] for b in bars], bottom=[b[1] for b in bars], width=0.6, color=[b[5] for b in bars])
    ends = [b[1] + b[2] for b in bars]
    ax.errorbar(xs, ends, yerr=[[e - b[3] for e, b in zip(ends, bars)], [b[4] - e for e, b in zip(ends, bars)]],
                fmt="none", ecolor="black", capsize=3, lw=1)
    for x, level in zip(xs[:-1], ends[:-1]):  # a thin line carries each level over to the next bar
        ax.plot([x + 0.3, x + 0.7], [level, level], color="dimgrey", lw=0.8)
    ax.set_xticks(xs, [b[0] for b in bars], fontsize=8)
    ax.set_ylim(0.0, 100.0)
    ax.set_xlim(-0.6, len(bars) - 0.4)
    return fig
