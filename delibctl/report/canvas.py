"""What every report figure shares: its size and resolution, the selectors' colours and
order, an empty figure's message, and the canvas (matplotlib's Agg, no pyplot)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FIGSIZE = (6.4, 4.0)
DPI = 150  # every figure is FIGSIZE * DPI = 960 x 600 pixels (the page's width), but the heatmap, which grows


def png_data(fig: Any) -> bytes:
    """A figure as PNG bytes at the report's resolution: what ``fig.savefig(f, dpi=DPI)`` writes,
    the same pixels, from our own PNG writer (png.py says why). The figure's own resolution is
    kept, as savefig keeps it. The figure is on an Agg canvas, as :func:`render.new_figure`
    makes every figure of ours."""
    import matplotlib
    import numpy as np

    from delibctl.report.png import png_bytes

    kept = fig.dpi
    fig.dpi = DPI
    try:
        fig.canvas.draw()
        return png_bytes(np.asarray(fig.canvas.buffer_rgba()), DPI,
                         {"Software": f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"})
    finally:
        fig.dpi = kept


def save_png(fig: Any, path: Path) -> None:
    """A figure as a PNG file at the report's resolution (:func:`png_data`)."""
    Path(path).write_bytes(png_data(fig))


LEGEND_SIZE = 9  # points: every legend of the report's figures

# The coordinator stands apart in every bar chart; the fixed arms share a colour; the other selectors are grey.
COORDINATOR, FIXED_ARM, OTHER_SELECTOR = "tab:orange", "tab:blue", "tab:grey"


def selector_colour(name: str, arms: set[str] | frozenset[str] = frozenset()) -> str:
    """A selector's colour in the study's bar charts and trade-off: the coordinator's own."""
    return COORDINATOR if name == "coordinated" else FIXED_ARM if name in arms else OTHER_SELECTOR

# The axes' (left, bottom, right, top) of a figure with a title and plain axis labels.
PLAIN = (0.12, 0.12, 0.97, 0.92)


def report_figure(margins: tuple[float, float, float, float]) -> tuple[Figure, Axes]:
    """A figure of the report's size, its axes at ``margins`` (left, bottom, right, top)."""
    from delibctl.report.render import new_figure

    return new_figure(FIGSIZE, margins, DPI)


def say_empty(ax: Axes, why: str) -> None:
    """An empty plot would look like a bug: the axes say, in their middle, what is missing."""
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, why, transform=ax.transAxes, ha="center", va="center", fontsize=10, color="dimgrey",
            multialignment="center")


def evaluated(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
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
