"""A profile set as a picture: Q(class, process, budget) for every class it has entries for,
one row per class and one column per arm, the lowest Q of each row marked."""

from __future__ import annotations

from typing import TYPE_CHECKING

from delibctl.report.canvas import FIGSIZE, report_figure, say_empty
from delibctl.report.heatmap import HEATMAP_MARGINS_IN, HEATMAP_ROW_IN

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from delibctl.coordination.profiles import ProfileTable
    from delibctl.perception.layout import ClassLayout


def profile_heatmap(table: ProfileTable, layout: ClassLayout, title: str) -> Figure:
    """Rows: the classes with an entry (named by the layout the set was learnt under); columns:
    the arms, cheapest budget first; each cell the expected error Q (m; lower is better), blank
    where the arm has no entry; a dot on each row's lowest Q."""
    import numpy as np

    from delibctl.report.render import new_figure

    entries = list(table)
    if not entries:
        fig, ax = report_figure((0.12, 0.12, 0.97, 0.92))
        ax.set_title(title, fontsize=10)
        say_empty(ax, "no entry learnt yet")
        return fig
    classes = sorted({c for (c, _d, _t), _p in entries})
    arms = sorted({(d, t) for (_c, d, t), _p in entries}, key=lambda a: (a[1], a[0]))
    grid = np.full((len(classes), len(arms)), np.nan)
    for (c, d, t), p in entries:
        grid[classes.index(c), arms.index((d, t))] = p.q
    rows = [layout.label(c) if c < layout.count else f"class {c}" for c in classes]
    _left, bottom, right, top = HEATMAP_MARGINS_IN
    left = 0.5 + 0.06 * max(len(r) for r in rows)  # a 7-point monospaced character is 0.06 in wide
    width, height = left + right + 0.55 * len(arms) + 0.5, max(FIGSIZE[1], bottom + top + HEATMAP_ROW_IN * len(classes))
    fig, ax = new_figure((width, height), (left / width, bottom / height, 1 - right / width, 1 - top / height))
    im = ax.imshow(np.ma.masked_invalid(grid), aspect="auto", cmap="viridis_r", interpolation="nearest")
    ax.set_yticks(range(len(classes)), rows, fontsize=7, family="monospace")
    ax.set_xticks(range(len(arms)), [f"{d} {t:g} ms" for d, t in arms], fontsize=7, rotation=60, ha="left",
                  rotation_mode="anchor")
    ax.xaxis.tick_top()
    ax.tick_params(length=0)
    best = [int(np.nanargmin(r)) for r in grid]
    ax.plot(best, range(len(classes)), "o", ms=3, color="white", mec="black", mew=0.5, ls="")
    ax.set_title(title, fontsize=10, pad=8)
    bar = fig.add_axes((left / width, 0.42 / height, 1 - (left + right) / width, 0.12 / height))
    fig.colorbar(im, cax=bar, orientation="horizontal")
    bar.tick_params(labelsize=7)
    bar.set_xlabel("Q: expected error (m), lower is better; dot: each row's lowest", fontsize=8)
    ax.set_ylabel(f"problem class ({'·'.join(layout.names)})", fontsize=8)
    return fig
