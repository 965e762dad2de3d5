"""Drawing one trial: field, players, goal area, the ball's and the goalie's paths and the
predictions made each cycle (matplotlib, headless; imported only when a picture is asked for).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.config import WorldConfig
from delibctl.trial import TrialResult
from delibctl.world.field import goal_rect

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


TRIAL_FIGSIZE = (4.8, 6.0)  # inches at 100 dpi: the field is portrait (4 m x 5 m)

# One colour per thing, the same in the still and the animation.
BALL, GOALIE, PLAYERS, PREDICTIONS, GOAL_AREA = "tab:blue", "tab:green", "tab:red", "tab:purple", "gold"


def new_figure(figsize: tuple[float, float], margins: tuple[float, float, float, float],
               dpi: float = 100) -> tuple[Figure, Axes]:
    """A figure and its one axes on a headless Agg canvas, without pyplot.

    ``margins`` are the axes' (left, bottom, right, top) as fractions of the figure. Fixed
    margins instead of ``tight_layout``: our figures have fixed sizes and labels, and measuring
    every text box to place them cost a third of each figure's drawing time.
    """
    from matplotlib.figure import Figure

    from delibctl.report.agg import report_canvas

    fig = Figure(figsize=figsize, dpi=dpi)
    report_canvas()(fig)
    left, bottom, right, top = margins
    fig.subplots_adjust(left=left, bottom=bottom, right=right, top=top)
    return fig, fig.add_subplot()


def trial_id(result: TrialResult) -> str:
    """What names a trial when no run does: its seed (as `simulate --seed` takes it)."""
    return f"trial seed {result.seed}"


def _field(cfg: WorldConfig, result: TrialResult, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    from matplotlib.patches import Circle, Rectangle

    # Landscape (the report): the time's colour bar and the legend beside the field; portrait:
    # the colour bar beside it, a legend row below it.
    wide = figsize[0] > figsize[1]
    fig, ax = new_figure(figsize, (0.08, 0.11, 0.56, 0.93) if wide else (0.11, 0.17, 0.86, 0.95))
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_xlim(-0.1, cfg.field_width + 0.1)
    ax.set_ylim(-0.1, cfg.field_length + 0.1)
    ax.set_aspect("equal")
    # The limits are the field's, fixed above: add_artist, not add_patch, whose data limits
    # (every Bezier segment's extrema of every circle) would change nothing drawn.
    ax.add_artist(Rectangle((0, 0), cfg.field_width, cfg.field_length, fill=False, lw=2, color="black"))
    x0, y0, x1, y1 = goal_rect(cfg)
    ax.add_artist(Rectangle((x0, y0), x1 - x0, y1 - y0, color=GOAL_AREA, alpha=0.5))
    if result.scenario is not None:
        for p in result.scenario.players:
            ax.add_artist(Circle(p, cfg.player_radius, color=PLAYERS))
    return fig, ax


def _legend(ax: Axes, handles: list[Any], wide: bool) -> None:
    """Off the field, never on it: a player or the ball may be anywhere on it."""
    if wide:  # right of the colour bar: one compact column
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.32, 1.0), fontsize=7, frameon=False,
                  handlelength=1.5, borderaxespad=0.0)
    else:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=7,
                  frameon=False, handlelength=1.5, columnspacing=1.0)


def _fixed(cfg: WorldConfig, result: TrialResult) -> list[Any]:
    """The legend's entries for what does not move: the goal area and the players."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out: list[Any] = [Patch(color=GOAL_AREA, alpha=0.5, label="goal area")]
    if result.scenario is not None and result.scenario.players:
        out.append(Line2D([], [], ls="", marker="o", ms=9, color=PLAYERS, label="players"))
    return out


ARROW_EVERY_S = 0.5  # an arrowhead on the ball's path each half second of trial time


def trial_figure(cfg: WorldConfig, result: TrialResult, figsize: tuple[float, float] = TRIAL_FIGSIZE,
                 title: str | None = None) -> Figure:
    """The whole trial on one picture; ``title`` names the trial (default :func:`trial_id`).
    The ball's path is coloured by time (the colour bar is in seconds) with an arrowhead every
    :data:`ARROW_EVERY_S`; each cycle's prediction is a cross in the colour of the time it was made."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig, ax = _field(cfg, result, figsize)
    rows = result.trajectory
    end = max(rows[-1][0] if rows else 0.0, 1e-9)
    norm = _time_norm(end)
    _time_path(ax, rows, norm)
    (goalie,) = ax.plot([r[5] for r in rows], [r[6] for r in rows], color=GOALIE, lw=2, label="goalie")
    if rows:
        ax.add_artist(Circle((rows[-1][5], rows[-1][6]), cfg.robot_radius, color=GOALIE, alpha=0.4))  # see _field
        ax.plot([rows[0][1]], [rows[0][2]], "o", mfc="white", mec="black", ms=6, zorder=4)
    ax.scatter([c.predicted[0] for c in result.cycles], [c.predicted[1] for c in result.cycles], marker="x", s=22,
               c=[c.t for c in result.cycles], cmap=TIME_CMAP, norm=norm, linewidths=1.2, zorder=4)
    # From the axes' left edge, not centred on them: a run's name is long.
    ax.set_title(f"{title or trial_id(result)}: {result.outcome}, {len(result.cycles)} cycles", fontsize=8,
                 loc="left")
    ax.apply_aspect()  # the field's box, now that its aspect is kept: the colour bar goes beside it
    box = ax.get_position()
    bar = fig.add_axes((box.x1 + 0.02, box.y0, 0.025 * figsize[1] / figsize[0] * 1.6, box.height))
    from matplotlib.cm import ScalarMappable

    fig.colorbar(ScalarMappable(norm=norm, cmap=TIME_CMAP), cax=bar)
    bar.set_ylabel("time since the kick (s)", fontsize=7)
    bar.tick_params(labelsize=7)
    ball = Line2D([], [], color=_time_colour(norm, end / 2), lw=1.5, marker=">", ms=5, label="ball (colour: time)")
    kick = Line2D([], [], ls="", marker="o", mfc="white", mec="black", ms=6, label="kick")
    predictions = Line2D([], [], ls="", marker="x", color="dimgrey", ms=5, label="predictions (cycle end)")
    _legend(ax, [*_fixed(cfg, result), kick, ball, goalie, predictions], wide=figsize[0] > figsize[1])
    return fig


TIME_CMAP = "viridis"


def _time_norm(end: float) -> Any:
    from matplotlib.colors import Normalize

    return Normalize(0.0, end)


def _time_colour(norm: Any, t: Any, as_bytes: bool = False) -> Any:
    """The colour a time (or each of an array of times) is drawn in: the colour map's own
    lookup, as RGBA floats or, ``as_bytes``, the bytes a pixel gets."""
    from matplotlib import colormaps

    return colormaps[TIME_CMAP](norm(t), bytes=as_bytes)


def _time_path(ax: Axes, rows: Sequence[Any], norm: Any) -> None:
    """The ball's path coloured by time, each step's segment in the colour of the time it
    starts at, an arrowhead every ARROW_EVERY_S."""
    import numpy as np
    from matplotlib.collections import LineCollection

    if len(rows) < 2:
        return
    xy = np.array([(r[1], r[2]) for r in rows])
    t = np.array([r[0] for r in rows])
    # The colour map has a few hundred colours and a trial a few thousand steps: consecutive
    # steps of one colour are one polyline, not a path each (building ~2,000 paths was most of
    # the figure's time), and every step keeps the colour its own time maps to.
    colour = _time_colour(norm, t[:-1], as_bytes=True)
    starts = np.flatnonzero(np.r_[True, (colour[1:] != colour[:-1]).any(axis=1)])
    ends = np.r_[starts[1:], len(colour)]
    pieces = [xy[a:b + 1] for a, b in zip(starts, ends)]
    path = LineCollection(pieces, cmap=TIME_CMAP, norm=norm, linewidths=1.5, gid="ball-path")
    path.set_array(t[starts])
    ax.add_collection(path, autolim=False)  # the field's limits (see _field)
    for at in np.arange(ARROW_EVERY_S, t[-1], ARROW_EVERY_S):
        i = int(np.searchsorted(t, at))
        j = min(i + 5, len(xy) - 1)  # the direction over the next few steps
        if i < j and np.hypot(*(xy[j] - xy[i])) > 1e-6:
            ax.annotate("", xy=xy[j], xytext=xy[i], gid="ball-arrow",
                        arrowprops={"arrowstyle": "-|>", "color": _time_colour(norm, at), "lw": 1.2,
                                    "mutation_scale": 11, "shrinkA": 0, "shrinkB": 0})


def render_png(cfg: WorldConfig, result: TrialResult, path: Path, figsize: tuple[float, float] = TRIAL_FIGSIZE,
               title: str | None = None) -> None:
    """The trial as a PNG of ``figsize`` inches at 100 dpi; the field keeps its aspect."""
    trial_figure(cfg, result, figsize, title).savefig(path, format="png")


def trial_animation(cfg: WorldConfig, result: TrialResult, fps: int = 25,
                    title: str | None = None) -> tuple[Figure, Callable[[int], tuple[Any, ...]], int]:
    """The figure, a function that draws frame ``i`` (returning what it changed) and the
    number of frames: the trajectory every 1/``fps`` s, each frame stamped with its time. A
    cycle's prediction appears once its deliberation has had its budget."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig, ax = _field(cfg, result, TRIAL_FIGSIZE)
    rows = result.trajectory
    stride = max(1, round(1.0 / (fps * cfg.dt)))
    frames = rows[::stride] or rows
    # Kept as Circles (add_patch returns its argument, typed as any Patch: no centre to move).
    ball = Circle((0, 0), max(cfg.ball_radius, 0.04), color=BALL, zorder=3)
    goalie = Circle((0, 0), cfg.robot_radius, color=GOALIE, zorder=3)
    ax.add_patch(ball)
    ax.add_patch(goalie)
    (trail,) = ax.plot([], [], color=BALL, lw=1, label="ball's path")
    (predicted,) = ax.plot([], [], "x", color=PREDICTIONS, ms=5, label="predictions (cycle end)")
    ax.set_title(f"{title or trial_id(result)}: {result.outcome}", fontsize=9, loc="left")
    clock = ax.set_title("", fontsize=9, loc="right")
    made = [(c.t + c.budget_ms / 1000.0, c.predicted) for c in result.cycles]
    moving = [Line2D([], [], ls="", marker="o", ms=5, color=BALL, label="ball"), trail,
              Line2D([], [], ls="", marker="o", ms=9, color=GOALIE, label="goalie"), predicted]
    _legend(ax, [*_fixed(cfg, result), *moving], wide=False)

    def draw(i: int) -> tuple[Any, ...]:
        r = frames[i]
        ball.center, goalie.center = (r[1], r[2]), (r[5], r[6])
        trail.set_data([q[1] for q in frames[: i + 1]], [q[2] for q in frames[: i + 1]])
        shown = [p for at, p in made if at <= r[0] + 1e-9]
        predicted.set_data([p[0] for p in shown], [p[1] for p in shown])
        clock.set_text(f"t = {r[0]:.2f} s")
        return ball, goalie, trail, predicted, clock

    return fig, draw, len(frames)


def render_gif(cfg: WorldConfig, result: TrialResult, path: Path, fps: int = 25, title: str | None = None) -> None:
    """The trial animated, ``fps`` frames a second of trial time, looping.

    What stays still is drawn once and each frame draws only what moves over it (blitting):
    matplotlib's animation writer redraws the whole figure per frame, ten times slower.
    """
    from PIL import Image

    fig, draw, frames = trial_animation(cfg, result, fps, title)
    canvas = fig.canvas
    moving = draw(0)
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    still = canvas.copy_from_bbox(fig.bbox)  # type: ignore[attr-defined]
    images = []
    for i in range(frames):
        canvas.restore_region(still)  # type: ignore[attr-defined]
        for artist in draw(i):
            fig.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", canvas.get_width_height(), bytes(canvas.buffer_rgba()),  # type: ignore[attr-defined]
                                       "raw", "RGBA", 0, 1))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
