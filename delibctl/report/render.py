"""Drawing one trial: field, players, goal area, the ball's and the goalie's paths and the
predictions made each cycle (matplotlib, headless; imported only when a picture is asked for).
"""

from __future__ import annotations

from pathlib import Path

from delibctl.config import WorldConfig
from delibctl.trial import TrialResult
from delibctl.world.layout import goal_rect


TRIAL_FIGSIZE = (4.8, 6.0)  # inches at 100 dpi: the field is portrait (4 m x 5 m)


def new_figure(figsize: tuple[float, float], margins: tuple[float, float, float, float]):  # type: ignore[no-untyped-def]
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


def _figure(cfg: WorldConfig, result: TrialResult, figsize: tuple[float, float]):  # type: ignore[no-untyped-def]
    from matplotlib.patches import Circle, Rectangle

    wide = figsize[0] > figsize[1]
    fig, ax = new_figure(figsize, (0.06, 0.07, 0.62, 0.94) if wide else (0.09, 0.07, 0.98, 0.94))
    ax.set_xlim(-0.1, cfg.field_width + 0.1)
    ax.set_ylim(-0.1, cfg.field_length + 0.1)
    ax.set_aspect("equal")
    ax.add_patch(Rectangle((0, 0), cfg.field_width, cfg.field_length, fill=False, lw=2, color="black"))
    x0, y0, x1, y1 = goal_rect(cfg)
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="gold", alpha=0.5, label="goal area"))
    if result.scenario is not None:
        for p in result.scenario.players:
            ax.add_patch(Circle(p, cfg.player_radius, color="tab:red"))
    return fig, ax


def render_png(cfg: WorldConfig, result: TrialResult, path: Path, figsize: tuple[float, float] = TRIAL_FIGSIZE) -> None:
    """The trial as a PNG of ``figsize`` inches at 100 dpi; the field keeps its aspect."""
    from matplotlib.patches import Circle

    fig, ax = _figure(cfg, result, figsize)
    rows = result.trajectory
    if rows:
        ax.plot([r[1] for r in rows], [r[2] for r in rows], color="tab:blue", lw=1, label="ball")
        ax.plot([r[5] for r in rows], [r[6] for r in rows], color="tab:green", lw=2, label="goalie")
        ax.add_patch(Circle((rows[-1][5], rows[-1][6]), cfg.robot_radius, color="tab:green", alpha=0.4))
    for c in result.cycles:
        ax.plot([c.predicted[0]], [c.predicted[1]], "x", color="tab:purple", ms=5)
    ax.plot([], [], "x", color="tab:purple", label="predictions (cycle end)")
    ax.set_title(f"trial {result.seed}: {result.outcome}, {len(result.cycles)} cycles", fontsize=9)
    if figsize[0] > figsize[1]:  # landscape (the report): the legend beside the field, not on it
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    else:
        ax.legend(loc="upper right", fontsize=7)
    fig.savefig(path, format="png")


def render_gif(cfg: WorldConfig, result: TrialResult, path: Path, fps: int = 25) -> None:
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    fig, ax = _figure(cfg, result, TRIAL_FIGSIZE)
    rows = result.trajectory
    stride = max(1, int(round(1.0 / (fps * cfg.dt))))
    frames = rows[::stride] or rows
    ball = Circle((0, 0), max(cfg.ball_radius, 0.04), color="tab:blue")
    robot = Circle((0, 0), cfg.robot_radius, color="tab:green")
    ax.add_patch(ball)
    ax.add_patch(robot)
    (trail,) = ax.plot([], [], color="tab:blue", lw=1)

    def draw(i: int):  # type: ignore[no-untyped-def]
        r = frames[i]
        ball.center, robot.center = (r[1], r[2]), (r[5], r[6])
        upto = frames[: i + 1]
        trail.set_data([q[1] for q in upto], [q[2] for q in upto])
        return ball, robot, trail

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=True)
    anim.save(str(path), writer=PillowWriter(fps=fps))
