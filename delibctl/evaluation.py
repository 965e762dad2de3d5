"""Evaluation (Figure 3): the error a cycle's prediction is scored on, and the reward from it.

The error is the Euclidean distance between the predicted and the actual ball centre (section
IV.B), taken where ``evaluation.measure`` says (docs/decisions.md, "evaluation measure"):

- ``cycle``: the paper's literal measure, at the end of the 200 ms cycle;
- ``horizon``: the mean distance at every ``sample_period`` over the next ``horizon_s`` seconds,
  the stretch of the prediction the interception plan is made from;
- ``plan``: not the prediction but what it made the goalie do (section III: "the evaluation
  may be based on the success of the plan"): the distance by which the actual ball passes the
  point the goalie heads for, once the goalie can be there (the arm's modelled delay plus its
  travel from its observed state), less the contact radius, floored at 0 (:func:`plan_miss`).

A window that the trial (or the goalie's touch, after which the ball's path is the goalie's
doing) cuts short is scored on the instants it has; one with none at the moment it ended.
Profiles learn the error itself (Q is an expected error, lower is better); the reward stored
beside it is its negative, for readers who think of bandits as maximising.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Callable, Sequence
from itertools import chain

import numpy as np

from delibctl.config import EvaluationConfig, WorldConfig
from delibctl.deliberation.base import PredictedPath, meeting_box
from delibctl.sequencing import BRAKE_MARGIN
from delibctl.world.field import contact_radius

Vec = tuple[float, float]


def prediction_error(predicted: Vec, actual: Vec) -> float:
    return math.hypot(predicted[0] - actual[0], predicted[1] - actual[1])


def reward(error: float) -> float:
    return -error


def window(cfg: EvaluationConfig, cycle_period: float) -> float:
    """How long after a prediction its score is known (s)."""
    return cycle_period if cfg.measure == "cycle" else cfg.horizon_s


def offsets(cfg: EvaluationConfig, cycle_period: float, available: float) -> tuple[float, ...]:
    """The instants (s after the prediction) it is scored at, when ``available`` s of truth exist."""
    if cfg.measure == "cycle":
        return (min(cycle_period, available),)
    n = int(round(cfg.horizon_s / cfg.sample_period))
    out = tuple(k * cfg.sample_period for k in range(1, n + 1) if k * cfg.sample_period <= available + 1e-9)
    return out or (max(available, 0.0),)


def score(path: PredictedPath, at: tuple[float, ...], actual: Callable[[float], Vec]) -> float:
    """Mean distance between ``path`` and the truth at the offsets ``at`` (s after the prediction)."""
    return mean_distance(path, at, [actual(dt) for dt in at])


def mean_distance(path: PredictedPath, at: tuple[float, ...], truth: Sequence[Vec]) -> float:
    """:func:`score` with the truth at ``at`` already looked up (``truth[i]`` at ``at[i]``): a
    cycle's truth is shared by every prediction scored on it."""
    many = getattr(path, "positions", None)  # a chain's batch form; a plain PredictedPath one by one
    predicted = many(at) if many is not None else [path.position(dt) for dt in at]
    total = 0.0
    hypot = math.hypot
    for p, a in zip(predicted, truth):
        total += hypot(p[0] - a[0], p[1] - a[1])
    return total / len(at)


def path_rows(points: Sequence[Vec], tick: float) -> np.ndarray:
    """Rows (s after the first point, x, y) of ball positions ``tick`` s apart: :func:`plan_miss`'s path."""
    n = len(points)
    rows = np.empty((n, 3))
    rows[:, 0] = np.arange(n) * tick
    # From a flat iterator: numpy's conversion of a list of pairs was twice as slow (35 us a window).
    rows[:, 1:] = np.fromiter(chain.from_iterable(points), float, 2 * n).reshape(n, 2)
    return rows


def plan_miss(
    held: Vec, intent: tuple[Vec, float], robot: tuple[Vec, Vec], path: np.ndarray, w: WorldConfig
) -> float:
    """The ``plan`` measure of one arm (m): by how much the goalie, doing what this arm made it
    do, misses the actual ball over the window.

    The goalie starts from its observed (position, velocity) ``robot``. Until the arm's plan
    takes effect (``intent`` = (target, start s after the observation)) it keeps heading for
    ``held``, the target in force, so a long deliberation costs what the delay really costs
    (nothing, if the plan in force was right); from then on it heads for the arm's target,
    under the sequencing layer's speed and braking and the drive's acceleration limit
    (:func:`_drive`, a kinematic model of the engine's capped joint). The score is the least
    distance between the goalie and the ball over the window, less the contact radius, floored
    at 0: 0 when the plan (or the fallback the arm left in force) would have touched the ball.

    ``path`` holds rows (s after the observation, x, y) of the actual ball at every control
    tick over the window. A ball that never comes where a goalie in its box could touch it
    scores 0 for every arm: there was nothing to intercept, and no arm is to blame.
    """
    return plan_misses(held, [intent], robot, path, w)[0]


def plan_misses(
    held: Vec, intents: Sequence[tuple[Vec, float]], robot: tuple[Vec, Vec], path: np.ndarray, w: WorldConfig
) -> list[float]:
    """:func:`plan_miss` of every arm scored on one cycle, equal to it bit for bit.

    The arms of a cycle share their start: the goalie's observed state, the path, and the
    target in force, which each arm's goalie heads for until its own plan takes effect (most
    arms leave it unchanged). So the goalie heading for ``held`` is followed once, and each arm
    whose target differs goes on from that run's state at its own switch tick; every number is
    computed by the same operations in the same order as one arm alone, so the scores are the
    same floats (tests/test_evaluation.py holds them to the one-arm loop this replaced). The plan
    measure was a quarter of a training trial's time, one arm at a time.
    """
    x_lo, x_hi, y_lo, y_hi = meeting_box(w)
    xs_a, ys_a = path[:, 1], path[:, 2]
    inside = np.flatnonzero((xs_a >= x_lo) & (xs_a <= x_hi) & (ys_a >= y_lo) & (ys_a <= y_hi))
    if not len(inside):
        return [0.0] * len(intents)
    last = int(inside[-1])  # after the ball's last visit to where it can be touched, nothing changes
    # Python floats: the same IEEE doubles as the array's, without numpy's per-element cost.
    ts, xs, ys = (path[: last + 1, c].tolist() for c in range(3))
    touchable = [False] * (last + 1)
    for k in inside.tolist():
        touchable[k] = True
    run = _Run(ts, xs, ys, touchable, contact_radius(w), w.robot_max_speed, w.robot_max_acceleration)
    # Each arm's switch tick: the first tick whose drive heads for its target (none: it never
    # leaves the target in force within the window, and scores as the held run does).
    switches: dict[int, list[int]] = {}
    follows_held: list[int] = []
    for a, ((tx, ty), start) in enumerate(intents):
        k0 = bisect_left(ts, start - 1e-9)  # the first tick not before the start (ts increase)
        if k0 >= last or (tx == held[0] and ty == held[1]):
            follows_held.append(a)
        else:
            switches.setdefault(k0, []).append(a)
    out = [0.0] * len(intents)
    (px, py), (vx, vy) = robot
    state, best, k = (px, py, vx, vy), math.inf, 0
    for k0 in sorted(switches):
        state, best = run.follow(state, held, k, k0, best)
        if best <= run.contact:  # touched by tick k0 heading for ``held``: 0 for this arm and every later one
            return out
        k = k0
        for a in switches[k0]:
            out[a] = run.score(run.follow(state, intents[a][0], k0, last, best)[1])
    if follows_held:
        score = run.score(run.follow(state, held, k, last, best)[1])
        for a in follows_held:
            out[a] = score
    return out


class _Run:
    """The goalie followed over one cycle's window: :func:`plan_misses`' loop."""

    __slots__ = ("amax", "contact", "touchable", "ts", "vmax", "xs", "ys")

    def __init__(self, ts: list[float], xs: list[float], ys: list[float], touchable: list[bool],
                 contact: float, vmax: float, amax: float) -> None:
        self.ts, self.xs, self.ys, self.touchable = ts, xs, ys, touchable
        self.contact, self.vmax, self.amax = contact, vmax, amax

    def score(self, best: float) -> float:
        return 0.0 if best <= self.contact else best - self.contact

    def follow(self, state: tuple[float, float, float, float], goal: Vec, k: int, k_end: int,
               best: float) -> tuple[tuple[float, float, float, float], float]:
        """From ``state`` at tick ``k`` heading for ``goal``: the least gap to the ball at ticks
        k..k_end (with ``best``, the least before), and the state at tick ``k_end``; it stops
        at the first gap within contact. A goalie at rest on its goal stays there exactly
        (:func:`_drive` then returns its state unchanged, whatever the tick's length), so from
        then on it is not driven and only gaps are taken."""
        ts, xs, ys, touchable, contact = self.ts, self.xs, self.ys, self.touchable, self.contact
        px, py, vx, vy = state
        gx, gy = goal
        hypot = math.hypot
        moving = True
        for j in range(k, k_end + 1):
            if touchable[j]:
                gap = hypot(px - xs[j], py - ys[j])
                if gap < best:
                    best = gap
                    if best <= contact:
                        break
            if moving and j < k_end:
                nx, ny, nvx, nvy = _drive(px, py, vx, vy, gx, gy, ts[j + 1] - ts[j], self.vmax, self.amax)
                moving = not (vx == 0.0 and vy == 0.0 and nvx == 0.0 and nvy == 0.0 and nx == px and ny == py)
                px, py, vx, vy = nx, ny, nvx, nvy
        return (px, py, vx, vy), best


def _drive(px: float, py: float, vx: float, vy: float, tx: float, ty: float, dt: float,
           vmax: float, amax: float) -> tuple[float, float, float, float]:
    """The goalie's state ``dt`` s later heading for (tx, ty): the sequencing layer's setpoint
    (top speed, braking in time for the target: sequencing.BRAKE_MARGIN) reached under the
    acceleration limit, as the engine's capped drive joint does."""
    dx, dy = tx - px, ty - py
    d = math.hypot(dx, dy)
    if d < 1e-4:
        sx = sy = 0.0
    else:
        speed = min(vmax, BRAKE_MARGIN * math.sqrt(2 * amax * d))
        sx, sy = dx / d * speed, dy / d * speed
    ex, ey = sx - vx, sy - vy
    gap = math.hypot(ex, ey)
    tau = gap / amax  # time to reach the setpoint
    if tau >= dt:  # accelerating the whole tick
        f = amax * dt / gap
        nx, ny = vx + ex * f, vy + ey * f
        return px + (vx + nx) / 2 * dt, py + (vy + ny) / 2 * dt, nx, ny
    return (px + (vx + sx) / 2 * tau + sx * (dt - tau), py + (vy + sy) / 2 * tau + sy * (dt - tau), sx, sy)
