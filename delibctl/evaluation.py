"""Evaluation (Figure 3): the error a cycle's prediction is scored on, and the reward from it.

The error is the Euclidean distance between the predicted and the actual ball centre (section
IV.B), taken where ``evaluation.measure`` says (docs/decisions.md, "evaluation measure"):

- ``cycle``: the paper's literal measure, at the end of the 200 ms cycle;
- ``horizon``: the mean distance at every ``sample_period`` over the next ``horizon_s`` seconds,
  the stretch of the prediction the interception plan is made from.

A window that the trial (or the goalie's touch, after which the ball's path is the goalie's
doing) cuts short is scored on the instants it has; one with none at the moment it ended.
Profiles learn the error itself (Q is an expected error, lower is better); the reward stored
beside it is its negative, for readers who think of bandits as maximising.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from delibctl.config import EvaluationConfig
from delibctl.deliberation.base import PredictedPath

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
