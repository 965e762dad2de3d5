"""The trade-off: each selector's interceptions against its modelled reasoning time, with
their intervals, each point named beside it (labels.py places the names)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from delibctl.report.canvas import (
    NO_SELECTOR,
    OTHER_SELECTOR,
    PLAIN,
    evaluated,
    report_figure,
    say_empty,
    selector_colour,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def tradeoff_figure(summary: dict[str, Any]) -> Figure:
    import numpy as np
    from matplotlib.ticker import FuncFormatter

    fig, ax = report_figure(PLAIN)
    ax.set_xlabel("modelled reasoning time per 100 trials (ms)")
    ax.set_ylabel("interceptions (% of trials)")
    ax.set_title("interceptions vs modelled reasoning time: means, 95% intervals over runs", fontsize=10)
    selectors = evaluated(summary)
    if not selectors:
        say_empty(ax, NO_SELECTOR)
        return fig
    names = list(selectors)
    x = np.array([[s["reasoning_ms_per_100"][k] for k in ("mean", "low", "high")] for s in selectors.values()])
    y = np.array([[s["interceptions_pct"][k] for k in ("mean", "low", "high")] for s in selectors.values()])
    arms = set((summary.get("virtual_best") or {}).get("arm_budgets", {}))
    colors = [selector_colour(n, arms) for n in names]  # the bar charts' colours: the coordinator apart
    # One errorbar call for every selector (its bars take a colour each), not one per selector:
    # a call builds half a dozen artists, and drawing them was half this figure's time. Light, so
    # that the names and points over them read first.
    # matplotlib's stub allows one ecolor; errorbar hands a list on to its LineCollections (a colour a bar).
    ax.errorbar(x[:, 0], y[:, 0], xerr=[x[:, 0] - x[:, 1], x[:, 2] - x[:, 0]],
                yerr=[y[:, 0] - y[:, 1], y[:, 2] - y[:, 0]], fmt="none",
                ecolor=colors,  # type: ignore[arg-type]
                capsize=0, alpha=0.35, lw=1)
    ax.scatter(x[:, 0], y[:, 0], c=colors, s=POINT_AREA, zorder=3, edgecolors="black", linewidths=0.4)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(5))  # numbers like 1,400,000 need the room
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
        scale = fig.dpi / 100  # the placement's distances were set in pixels at 100 dpi
        anchors, ordered, bounds = [(at[i, 0], at[i, 1]) for i in order], [sizes[i] for i in order], (x0 + 2, y0 + 2, x1 - 2, y1 - 2)
        boxes = labels.place_labels(anchors, ordered, bounds, hard, soft, gap=4 * scale, reach=80 * scale,
                                    leader_from=10 * scale)
        if boxes is None:  # heaped: a column of names beside the heap, each with a line to its point
            boxes = labels.column_labels(anchors, ordered, bounds, hard, gap=3 * scale)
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
        arrow = {"arrowstyle": "-", "color": colors[i], "lw": 0.7, "shrinkA": 0, "shrinkB": radius * 72 / fig.dpi}
        ax.annotate(names[i], (x[i, 0], y[i, 0]), textcoords="offset pixels", color=_text_colour(colors[i]),
                    xytext=((bx0 + bx1) / 2 - px, (by0 + by1) / 2 - py), ha="center", va="center",
                    fontsize=LABEL_SIZE, zorder=4, arrowprops=arrow if gap > 10 * fig.dpi / 100 else None,
                    bbox={"boxstyle": "square,pad=0", "facecolor": "white", "edgecolor": "none", "alpha": 0.6})


def _text_colour(colour: str) -> str:
    """A point's name in its colour, darkened where that is too light to read (grey)."""
    return "black" if colour == OTHER_SELECTOR else colour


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
