"""The coordinator's choices: one row per problem class it met, one column per arm, each
cell the share of the class's cycles on which that arm acted, in discrete bins."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from delibctl.report.canvas import DPI, FIGSIZE, PLAIN, report_figure, say_empty

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from delibctl.perception.layout import ClassLayout

# The heatmap: one row per problem class that occurred, tall enough for its 7-point label.
HEATMAP_ROW_IN = 0.14
HEATMAP_MARGINS_IN = (2.65, 0.8, 0.6, 1.25)  # left (class labels), bottom (colour bar), right (counts), top


def _columns(cells: list[str], widths: list[int]) -> str:
    return " ".join(c.ljust(w) for c, w in zip(cells, widths))  # one width: the labels are right-aligned


# A share of 0 or 1 is what most cells hold: each gets its own colour, and the shares between
# fall in four bins, so that "always" and "nearly always" are told apart at a glance.
SHARE_BINS = (0.0, 1e-9, 0.25, 0.5, 0.75, 1 - 1e-9, 1.0 + 1e-9)
SHARE_NAMES = ("0", "<25%", "25-50%", "50-75%", "75-99%", "100%")
SHARE_COLOURS = ("#f4f4f4", "#c6dbef", "#6baed6", "#2171b5", "#08306b", "#e6550d")


def share_colours() -> tuple[Any, Any]:
    """The heatmap's discrete colour map and the norm that puts each share in its bin."""
    from matplotlib.colors import BoundaryNorm, ListedColormap

    return ListedColormap(list(SHARE_COLOURS)), BoundaryNorm(list(SHARE_BINS), len(SHARE_COLOURS))


def _separate_groups(ax: Axes, rows: list[list[str]]) -> None:
    """Lines between the rows where the first feature changes (thin: the second), so that a
    long table of classes reads in blocks."""
    for k in range(1, len(rows)):
        if rows[k][0] != rows[k - 1][0]:
            ax.axhline(k - 0.5, color="black", lw=1.2, gid="group-line")
        elif len(rows[k]) > 1 and rows[k][1] != rows[k - 1][1] and len(rows) >= 20:
            ax.axhline(k - 0.5, color="dimgrey", lw=0.4, gid="subgroup-line")


def heatmap_figure(data: tuple[list[tuple[int, str, float, int]], ClassLayout]) -> Figure:
    """Rows: the problem classes the coordinator met, named by the features of the layout they
    were classified under; columns: the arms it could choose; each cell the share of the
    class's cycles on which that arm acted."""
    import numpy as np
    from matplotlib.font_manager import FontProperties
    from matplotlib.transforms import blended_transform_factory

    from delibctl.report.render import new_figure
    from delibctl.report.textcolumn import TextColumn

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
    # The labels as a table: monospaced, each feature in its own column under its name. One
    # line per row, drawn by one artist: a Text per label (and tick labels before them) were
    # most of the figure's time. (A Text, or a cell, per word would not line up: Agg rounds each
    # string's bitmap to its own pixels, a pixel or two apart for words with descenders.)
    rows = [list(layout.label_parts(c)) for c in classes]
    widths = [max(len(f), *(len(r[k]) for r in rows)) for k, f in enumerate(layout.names)]
    left, bottom, right, top = HEATMAP_MARGINS_IN
    # Room for the label table: a 7-point monospaced character is 0.06 in wide; the axis title beside.
    left = max(left, 0.35 + 0.06 * (sum(widths) + len(widths) - 1))
    width, height = FIGSIZE[0], max(FIGSIZE[1], bottom + top + HEATMAP_ROW_IN * len(classes))
    fig, ax = new_figure((width, height), (left / width, bottom / height, 1 - right / width, 1 - top / height), DPI)
    cmap, norm = share_colours()
    im = ax.imshow(share, aspect="auto", cmap=cmap, norm=norm, interpolation="nearest")
    _separate_groups(ax, rows)
    ax.set_yticks([])
    beside = blended_transform_factory(ax.transAxes, ax.transData)  # x along the axes, y a row
    pad = 4 / (ax.get_position().width * width * fig.dpi)  # 4 px, in axes widths
    ys = range(len(classes))
    ax.add_artist(TextColumn([_columns(row, widths) for row in rows], ys, -pad, beside, ha="right",
                             fontproperties=FontProperties(family="monospace", size=7), gid="class"))
    # Each row's cycles beside it: a share of 1 over 2 cycles is weaker evidence than over 200.
    ax.add_artist(TextColumn([f"{int(n):,}" for n in totals], ys, 1 + pad, beside, fontproperties=FontProperties(size=7),
                             gid="cycles"))
    ax.text(-pad, 1, _columns(list(layout.names), widths), transform=ax.transAxes, ha="right", va="bottom",
            fontsize=7, family="monospace", fontweight="bold", gid="features")
    middle = 0.5 * (1 + (bottom - top) / height)  # of the axes, in figure heights
    fig.text(0.1 / width, middle, f"problem class ({len(classes)} of {layout.count} met)", rotation=90, ha="left",
             va="center", fontsize=8)
    fig.text(1 - right / width + 0.4 / width, middle, "cycles", rotation=90, ha="left", va="center",
             fontsize=8)  # 0.4 in right of the axes: past counts of up to 7 characters
    ax.set_xticks(range(len(arms)), [f"{d} {t:g} ms" for d, t in arms], fontsize=7, rotation=60, ha="left",
                  rotation_mode="anchor")
    ax.xaxis.tick_top()
    ax.tick_params(length=0)
    ax.set_title(title, fontsize=10, pad=8)
    bar = fig.add_axes((left / width, 0.42 / height, 1 - (left + right) / width, 0.12 / height))
    fig.colorbar(im, cax=bar, orientation="horizontal", ticks=[(a + b) / 2 for a, b in zip(SHARE_BINS, SHARE_BINS[1:])])
    bar.set_xticklabels(SHARE_NAMES)
    bar.tick_params(labelsize=7, length=0)
    bar.set_xlabel("share of the class's cycles", fontsize=8)
    return fig
