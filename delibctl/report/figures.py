"""The report's figures, from values to a matplotlib Figure (Agg, no pyplot): the paper's
Figures 10-12 with this study's numbers, and the figures beyond the paper. Nothing here
reads the store; a figure with too little data to show says so in its middle.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from delibctl.perception.layout import ClassLayout

FIGSIZE = (6.4, 4.0)
DPI = 100  # every figure is FIGSIZE * DPI = 640 x 400 pixels, but the heatmap, which grows with its rows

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
PLAIN = (0.12, 0.12, 0.97, 0.92)
BARS = (0.17, 0.27, 0.97, 0.91)  # rotated ticks ("quantitative (100 ms)"), tick labels up to 1,000,000 and a title
BARS_AND_LEGEND = (0.17, 0.27, 0.97, 0.85)  # the same with a row of legend under the title
TITLE_AND_LEGEND = (0.12, 0.12, 0.97, 0.80)  # two rows of legend between the title and the axes
WATERFALL = (0.12, 0.15, 0.97, 0.91)  # two lines of level tick labels (a name, a value) and a title

# The heatmap: one row per problem class that occurred, tall enough for its 7-point label.
HEATMAP_ROW_IN = 0.14
HEATMAP_MARGINS_IN = (2.65, 0.8, 0.6, 1.25)  # left (class labels), bottom (colour bar), right (counts), top


def draw_figure(out: Path, figure: tuple[str, Any]) -> str:
    """Draw one figure into ``out``: (a key of FIGURES, what it shows); returns its file name.

    What it shows: the study summary for Figures 10-12 and the trade-off, the choice counts
    and the class layout for the heatmap, (world config, trial result[, title]) for the example trial.
    """
    name, data = figure
    make_figure(name, data).savefig(out / name, format="png", dpi=DPI)
    return name


def figure_png(_: None, figure: tuple[str, Any]) -> tuple[str, bytes]:
    """One figure as :func:`draw_figure` takes it, returned as PNG bytes for the caller to write:
    on a dask cluster the worker drawing it may be on another machine than the report folder."""
    name, data = figure
    buffer = io.BytesIO()
    make_figure(name, data).savefig(buffer, format="png", dpi=DPI)
    return name, buffer.getvalue()


def make_figure(name: str, data: Any) -> Figure:
    """The figure ``name`` of FIGURES drawn from ``data`` (as :func:`draw_figure` takes it)."""
    if name == "figure10_rms.png":
        return _fig10(data)
    if name == "figure11_success.png":
        return _bars(data, "interceptions_pct", "interceptions (% of trials)", (0.0, 100.0))
    if name == "figure12_reasoning_time.png":
        return _bars(data, "reasoning_ms_per_100", "modelled reasoning ms per 100 trials", (0.0, None))
    if name == "tradeoff.png":
        return _tradeoff(data)
    if name == "choices_heatmap.png":
        return _heatmap(data)
    if name == DECOMPOSITION_FIGURE[0]:
        return _waterfall(data)
    if name == "example_trial.png":
        from delibctl.report.render import trial_figure

        world, result, *title = data
        return trial_figure(world, result, FIGSIZE, *title)  # the report's size; the field keeps its aspect
    raise ValueError(f"no figure named {name!r}")


def report_figure(margins: tuple[float, float, float, float]) -> tuple[Figure, Axes]:
    """A figure of the report's size, its axes at ``margins`` (left, bottom, right, top)."""
    from delibctl.report.render import new_figure

    return new_figure(FIGSIZE, margins)


def say_empty(ax: Axes, why: str) -> None:
    """An empty plot would look like a bug: the axes say, in their middle, what is missing."""
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, why, transform=ax.transAxes, ha="center", va="center", fontsize=10, color="dimgrey",
            multialignment="center")


def _evaluated(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The experiment-2 selectors with at least one run (a batch just begun has none): the
    selectors first, then the fixed arms in order of cost (selector_order)."""
    e2 = summary["experiment2"]
    return {n: e2[n] for n in selector_order(summary) if e2[n]["runs"]}


def selector_order(part: dict[str, Any]) -> list[str]:
    """A summary's experiment-2 selectors as tables and figures show them: the selectors in the
    summary's order, then the fixed arms (issue 26) cheapest process first, shallowest first."""
    arms = list((part.get("virtual_best") or {}).get("arm_budgets", {}))
    e2 = part["experiment2"]
    return [n for n in e2 if n not in arms] + [n for n in arms if n in e2]


def arm_label(name: str, part: dict[str, Any]) -> str:
    """A selector's name in a table or figure; a fixed arm named for its process (the paper's
    controls, at their largest budget) says its budget."""
    budgets = (part.get("virtual_best") or {}).get("arm_budgets", {})
    if name in budgets and "@" not in name:
        return f"{name} ({budgets[name][1]:g} ms)"
    return name


NO_SELECTOR = "no selector evaluated yet:\nfinish experiment 2 (delibctl reproduce --resume)"


def first_checkpoint(summary: dict[str, Any]) -> int:
    """Training trials before Figure 10's first checkpoint (an early one, else the first block)."""
    e = summary["config"]["experiment"]
    return min([*e.get("early_checkpoints", ()), e["block_trials"]])


def _fig10(summary: dict[str, Any]) -> Figure:
    fig, ax = report_figure(TITLE_AND_LEGEND)
    ax.set_title("Experiment 1: learnt Q vs held-out error", pad=34)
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
    for proc, blocks in sorted(per.items()):
        xs = sorted(blocks)
        rms = [math.sqrt(sum(r * r * n for r, _, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        floor = [math.sqrt(sum(f * f * n for _, f, n in blocks[x]) / sum(n for *_, n in blocks[x])) for x in xs]
        line = ax.plot(xs, rms, marker="o", label=f"{proc}: RMS")[0]
        # A dash marks each checkpoint's floor, so a floor of one checkpoint is seen too.
        dashed = ax.plot(xs, floor, ls="--", marker="_", ms=10, color=line.get_color(), alpha=0.7,
                         label=f"{proc}: floor")[0]
        handles += [line, dashed]
    # A log axis: the early checkpoints (1, 3, 10 trials), where Q is still moving, get as much
    # room as the blocks after them; ticks are the checkpoints themselves, thinned where close.
    checkpoints = sorted({x for blocks in per.values() for x in blocks})
    if checkpoints[0] > 0:
        ax.set_xscale("log")
        ticks = [checkpoints[-1]]  # the end of training keeps its label
        for x in reversed(checkpoints[:-1]):
            if math.log10(ticks[0] / x) >= 0.1:
                ticks.insert(0, x)
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.minorticks_off()
        if len(checkpoints) == 1:  # one x: keep the points off the axes' edges
            ax.set_xlim(checkpoints[0] / 2, checkpoints[0] * 2)
    else:
        ax.set_xlabel("training trials done")
    # Above the axes, not on them: any corner of the plot may hold a curve. One column per
    # process (the legend fills column by column), its RMS over its floor.
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(per), fontsize=8,
              frameon=False, handlelength=2.5)
    return fig


def _bars(summary: dict[str, Any], key: str, label: str, limits: tuple[float, float | None]) -> Figure:
    """Means with their 95% intervals; the axis kept to ``limits`` (what the measure can be:
    the intervals are clipped to it already, so no bar or whisker is cut)."""
    from matplotlib.ticker import FuncFormatter

    selectors = _evaluated(summary)
    ceiling = summary.get("ceiling") if key == "interceptions_pct" and selectors else None
    fig, ax = report_figure(BARS if ceiling is None else BARS_AND_LEGEND)
    ax.set_ylabel(label)
    if not selectors:
        say_empty(ax, NO_SELECTOR)
        return fig
    runs = max(s["runs"] for s in selectors.values())
    ax.set_title(f"mean and 95% interval over {runs} run{'s' if runs != 1 else ''}", fontsize=10,
                 pad=6 if ceiling is None else 20)
    names = list(selectors)
    means = [selectors[n][key]["mean"] for n in names]
    low = [m - selectors[n][key]["low"] for n, m in zip(names, means)]
    high = [selectors[n][key]["high"] - m for n, m in zip(names, means)]
    vb = summary.get("virtual_best") or {}
    arms = set(vb.get("arm_budgets", {}))
    # The coordinator stands out; the fixed arms share a colour; the other selectors are grey.
    colours = ["tab:orange" if n == "coordinated" else "tab:blue" if n in arms else "tab:grey" for n in names]
    bars = ax.bar([arm_label(n, summary) for n in names], means, yerr=[low, high], capsize=4, color=colours)
    if vb.get("sbs") in names:
        bars[names.index(vb["sbs"])].set_hatch("//")  # the single best fixed arm
    if ceiling is not None:
        level = ceiling["reachable_pct"]["mean"]
        ax.axhline(level, ls="--", color="tab:red", lw=1, label=f"reachability ceiling ({level:.0f}%)")
        if vb:
            level = vb["vbs_pct"]["mean"]
            ax.axhline(level, ls=":", color="tab:blue", lw=1.2, label=f"virtual best of the fixed arms ({level:.0f}%)")
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize=8, frameon=False, ncol=2)
    bottom, top = limits
    ax.set_ylim(bottom, top if top is not None else max(ax.get_ylim()[1], 1.0))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))  # 200,000 rather than 0.2 x 1e6
    if len(ax.get_xticks()) > 8:  # many selectors (online policies added): slanted further, each ending at its bar
        for label in ax.get_xticklabels():
            label.set(rotation=40, ha="right", rotation_mode="anchor", fontsize=8)
    else:
        ax.tick_params(axis="x", labelrotation=30)
    return fig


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


def _tradeoff(summary: dict[str, Any]) -> Figure:
    import numpy as np
    from matplotlib.ticker import FuncFormatter

    fig, ax = report_figure(PLAIN)
    ax.set_xlabel("modelled reasoning time per 100 trials (ms)")
    ax.set_ylabel("interceptions (% of trials)")
    ax.set_title("interceptions vs reasoning time")
    selectors = _evaluated(summary)
    if not selectors:
        say_empty(ax, NO_SELECTOR)
        return fig
    names = list(selectors)
    x = np.array([[s["reasoning_ms_per_100"][k] for k in ("mean", "low", "high")] for s in selectors.values()])
    y = np.array([[s["interceptions_pct"][k] for k in ("mean", "low", "high")] for s in selectors.values()])
    colors = [f"C{i % 10}" for i in range(len(names))]
    # One errorbar call for every selector (its bars take a colour each), not one per selector:
    # a call builds half a dozen artists, and drawing them was half this figure's time.
    ax.errorbar(x[:, 0], y[:, 0], xerr=[x[:, 0] - x[:, 1], x[:, 2] - x[:, 0]],
                yerr=[y[:, 0] - y[:, 1], y[:, 2] - y[:, 0]], fmt="none", ecolor=colors, capsize=0)
    ax.scatter(x[:, 0], y[:, 0], c=colors, s=POINT_AREA, zorder=3)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}"))
    # The intervals are clipped to what can be; keep the axes there too (time >= 0, 0-100%).
    ax.set_xlim(left=max(ax.get_xlim()[0], 0.0))
    ax.set_ylim(max(ax.get_ylim()[0], 0.0), min(ax.get_ylim()[1], 100.0))
    _label_points(ax, names, colors, x, y)
    return fig


POINT_AREA = 36.0  # points², scatter's default: a disc 6 pt (8 px) across
LABEL_SIZE = 8


def _label_points(ax: Axes, names: list[str], colors: list[str], x: Any, y: Any) -> None:
    """Name each point beside it, each name clear of the others, of every point and (where
    there is room) of the error bars, and inside the axes: placed on the names' measured
    sizes (delibctl.report.labels); where they do not fit, the axes grow and they are placed
    again. A name set away from its point gets a thin line to it."""
    import numpy as np

    from delibctl.report import labels

    fig = ax.get_figure()
    assert fig is not None
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    sizes = []
    for n in names:  # a text's size does not depend on where it is
        probe = ax.text(0, 0, n, fontsize=LABEL_SIZE)
        e = probe.get_window_extent(renderer)
        sizes.append((e.width + 2, e.height))
        probe.remove()
    radius = math.sqrt(POINT_AREA) / 2 * fig.dpi / 72 + 1.5  # a point's disc, with an edge
    order = sorted(range(len(names)), key=lambda i: (x[i, 0], -y[i, 0]))  # along the time axis
    boxes = None
    for _ in range(6):
        at, lo, hi = (ax.transData.transform(np.column_stack([x[:, k], y[:, k]])) for k in range(3))
        hard = [(px - radius, py - radius, px + radius, py + radius) for px, py in at]
        soft = [(lo[i, 0], at[i, 1] - 1, hi[i, 0], at[i, 1] + 1) for i in range(len(names))]
        soft += [(at[i, 0] - 1, lo[i, 1], at[i, 0] + 1, hi[i, 1]) for i in range(len(names))]
        x0, y0, x1, y1 = ax.bbox.extents
        boxes = labels.place_labels([(at[i, 0], at[i, 1]) for i in order], [sizes[i] for i in order],
                                    (x0 + 2, y0 + 2, x1 - 2, y1 - 2), hard, soft)
        if boxes is not None:
            break
        _widen(ax, 0.12)
    if boxes is None:  # no room even so: a legend names the colours instead
        ax.legend(handles=[_dot(c, n) for c, n in zip(colors, names)], loc="upper left", bbox_to_anchor=(1.0, 1.0),
                  fontsize=LABEL_SIZE)
        return
    for i, (bx0, by0, bx1, by1) in zip(order, boxes):
        px, py = at[i]
        # The nearest the box comes to its point: beyond a few pixels, a line says whose it is.
        gap = math.hypot(max(bx0 - px, 0, px - bx1), max(by0 - py, 0, py - by1))
        arrow = {"arrowstyle": "-", "color": colors[i], "lw": 0.6, "shrinkA": 0, "shrinkB": radius * 72 / fig.dpi}
        ax.annotate(names[i], (x[i, 0], y[i, 0]), textcoords="offset pixels",
                    xytext=((bx0 + bx1) / 2 - px, (by0 + by1) / 2 - py), ha="center", va="center",
                    fontsize=LABEL_SIZE, zorder=4, arrowprops=arrow if gap > 10 else None,
                    bbox={"boxstyle": "square,pad=0", "facecolor": "white", "edgecolor": "none", "alpha": 0.6})


def _dot(color: str, label: str) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], ls="", marker="o", color=color, label=label)


def _widen(ax: Axes, share: float) -> None:
    """Grow the axes' limits by ``share`` of their span on every side that can grow (time
    stays >= 0, interceptions within 0-100%)."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    dx, dy = (x1 - x0) * share, (y1 - y0) * share
    ax.set_xlim(max(x0 - dx, 0.0), x1 + dx)
    ax.set_ylim(max(y0 - dy, 0.0), min(y1 + dy, 100.0))


def _columns(cells: list[str], widths: list[int]) -> str:
    return " ".join(c.ljust(w) for c, w in zip(cells, widths))  # one width: the labels are right-aligned


def _heatmap(data: tuple[list[tuple[int, str, float, int]], ClassLayout]) -> Figure:
    """Rows: the problem classes the coordinator met, named by the features of the layout they
    were classified under; columns: the arms it could choose; each cell the share of the
    class's cycles on which that arm acted."""
    import numpy as np
    from matplotlib.transforms import blended_transform_factory

    from delibctl.report.render import new_figure

    choices, layout = data

    title = "coordinator's choice per problem class"
    classes = sorted({c for c, *_ in choices})
    if not classes:
        fig, ax = report_figure(PLAIN)
        ax.set_title(title)
        say_empty(ax, "no coordinated cycle recorded yet:\nrun experiment 2's coordinated selector")
        return fig
    arms = sorted({(d, t) for _, d, t, _ in choices}, key=lambda a: (a[1], a[0]))
    grid = np.zeros((len(classes), len(arms)))
    for c, d, t, n in choices:
        grid[classes.index(c), arms.index((d, t))] += n
    totals = grid.sum(axis=1)
    share = grid / totals[:, None]
    # The labels as a table: monospaced, each feature in its own column under its name. Texts
    # placed on the rows rather than tick labels: 72 rows of ticks on two axes took 0.3 s.
    rows = [list(layout.label_parts(c)) for c in classes]
    widths = [max(len(f), *(len(r[k]) for r in rows)) for k, f in enumerate(layout.names)]
    left, bottom, right, top = HEATMAP_MARGINS_IN
    # Room for the label table: a 7-point monospaced character is 0.06 in wide; the axis title beside.
    left = max(left, 0.35 + 0.06 * (sum(widths) + len(widths) - 1))
    width, height = FIGSIZE[0], max(FIGSIZE[1], bottom + top + HEATMAP_ROW_IN * len(classes))
    fig, ax = new_figure((width, height), (left / width, bottom / height, 1 - right / width, 1 - top / height))
    im = ax.imshow(share, aspect="auto", cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
    ax.set_yticks([])
    beside = blended_transform_factory(ax.transAxes, ax.transData)  # x along the axes, y a row
    pad = 4 / (ax.get_position().width * width * fig.dpi)  # 4 px, in axes widths
    for k, (row, n) in enumerate(zip(rows, totals)):
        ax.text(-pad, k, _columns(row, widths), transform=beside, ha="right", va="center", fontsize=7,
                family="monospace", gid="class")
        # Each row's cycles beside it: a share of 1 over 2 cycles is weaker evidence than over 200.
        ax.text(1 + pad, k, f"{int(n):,}", transform=beside, ha="left", va="center", fontsize=7, gid="cycles")
    ax.text(-pad, 1, _columns(list(layout.names), widths), transform=ax.transAxes, ha="right", va="bottom",
            fontsize=7, family="monospace", fontweight="bold", gid="features")
    middle = 0.5 * (1 + (bottom - top) / height)  # of the axes, in figure heights
    fig.text(0.1 / width, middle, f"problem class ({len(classes)} of {layout.count} met)", rotation=90, ha="left",
             va="center", fontsize=8)
    fig.text(1 - right / width + 40 / (width * fig.dpi), middle, "cycles", rotation=90, ha="left", va="center",
             fontsize=8)  # 40 px right of the axes: past counts of up to 7 characters
    ax.set_xticks(range(len(arms)), [f"{d} {t:g} ms" for d, t in arms], fontsize=7, rotation=60, ha="left",
                  rotation_mode="anchor")
    ax.xaxis.tick_top()
    ax.tick_params(length=0)
    ax.set_title(title, fontsize=10, pad=8)
    bar = fig.add_axes((left / width, 0.42 / height, 1 - (left + right) / width, 0.12 / height))
    fig.colorbar(im, cax=bar, orientation="horizontal")
    bar.tick_params(labelsize=7)
    bar.set_xlabel("share of the class's cycles", fontsize=8)
    return fig
