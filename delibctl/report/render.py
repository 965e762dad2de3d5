"""Drawing one trial: field, players, goal area, the ball's and the goalie's paths and the
predictions made each cycle (matplotlib, headless; imported only when a picture is asked for).
"""

from __future__ import annotations

from collections.abc import Callable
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


def new_figure(figsize: tuple[float, float], margins: tuple[float, float, float, float]) -> tuple[Figure, Axes]:
    """A figure and its one axes on a headless Agg canvas, without pyplot.

    ``margins`` are the axes' (left, bottom, right, top) as fractions of the figure. Fixed
    margins instead of ``tight_layout``: our figures have fixed sizes and labels, and measuring
    every text box to place them cost a third of each figure's drawing time.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=100)
    FigureCanvasAgg(fig)
    left, bottom, right, top = margins
    fig.subplots_adjust(left=left, bottom=bottom, right=right, top=top)
    return fig, fig.add_subplot()


def trial_id(result: TrialResult) -> str:
    """What names a trial when no run does: its seed (as `simulate --seed` takes it)."""
    return f"trial seed {result.seed}"


def _field(cfg: WorldConfig, result: TrialResult, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    from matplotlib.patches import Circle, Rectangle

    # Landscape (the report): the legend beside the field; portrait: a legend row below it.
    wide = figsize[0] > figsize[1]
    fig, ax = new_figure(figsize, (0.06, 0.07, 0.62, 0.94) if wide else (0.09, 0.15, 0.98, 0.95))
    ax.set_xlim(-0.1, cfg.field_width + 0.1)
    ax.set_ylim(-0.1, cfg.field_length + 0.1)
    ax.set_aspect("equal")
    ax.add_patch(Rectangle((0, 0), cfg.field_width, cfg.field_length, fill=False, lw=2, color="black"))
    x0, y0, x1, y1 = goal_rect(cfg)
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=GOAL_AREA, alpha=0.5))
    if result.scenario is not None:
        for p in result.scenario.players:
            ax.add_patch(Circle(p, cfg.player_radius, color=PLAYERS))
    return fig, ax


def _legend(ax: Axes, handles: list[Any], wide: bool) -> None:
    """Off the field, never on it: a player or the ball may be anywhere on it."""
    if wide:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    else:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3, fontsize=7,
                  frameon=False)


def _fixed(cfg: WorldConfig, result: TrialResult) -> list[Any]:
    """The legend's entries for what does not move: the goal area and the players."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out: list[Any] = [Patch(color=GOAL_AREA, alpha=0.5, label="goal area")]
    if result.scenario is not None and result.scenario.players:
        out.append(Line2D([], [], ls="", marker="o", ms=9, color=PLAYERS, label="players"))
    return out


def trial_figure(cfg: WorldConfig, result: TrialResult, figsize: tuple[float, float] = TRIAL_FIGSIZE,
                 title: str | None = None) -> Figure:
    """The whole trial on one picture; ``title`` names the trial (default :func:`trial_id`)."""
    from matplotlib.patches import Circle

    fig, ax = _field(cfg, result, figsize)
    rows = result.trajectory
    (ball,) = ax.plot([r[1] for r in rows], [r[2] for r in rows], color=BALL, lw=1, label="ball")
    (goalie,) = ax.plot([r[5] for r in rows], [r[6] for r in rows], color=GOALIE, lw=2, label="goalie")
    if rows:
        ax.add_patch(Circle((rows[-1][5], rows[-1][6]), cfg.robot_radius, color=GOALIE, alpha=0.4))
    (predictions,) = ax.plot([c.predicted[0] for c in result.cycles], [c.predicted[1] for c in result.cycles],
                             "x", color=PREDICTIONS, ms=5, label="predictions (cycle end)")
    # From the axes' left edge, not centred on them: a run's name is long, and the legend
    # beside a landscape field leaves the room on the right.
    ax.set_title(f"{title or trial_id(result)}: {result.outcome}, {len(result.cycles)} cycles", fontsize=9,
                 loc="left")
    _legend(ax, [*_fixed(cfg, result), ball, goalie, predictions], wide=figsize[0] > figsize[1])
    return fig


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
    ball = ax.add_patch(Circle((0, 0), max(cfg.ball_radius, 0.04), color=BALL, zorder=3))
    goalie = ax.add_patch(Circle((0, 0), cfg.robot_radius, color=GOALIE, zorder=3))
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
