"""The ball rolling under the world's constant deceleration: how far, and how long.

World physics, not reasoning: the preprocessor (how far the ball rolls within the lookahead)
and the predictors (each leg of a predicted path) both use it.
"""

from __future__ import annotations

import math


def travel(speed: float, decel: float, t: float) -> float:
    """Distance rolled in time ``t`` from ``speed`` (stopping at zero)."""
    if t <= 0:
        return 0.0
    stop = speed / decel
    if t >= stop:
        return speed * speed / (2 * decel)
    return speed * t - 0.5 * decel * t * t


def time_to(speed: float, decel: float, distance: float) -> float:
    """Time to roll ``distance`` from ``speed``; infinite if the ball stops first."""
    disc = speed * speed - 2 * decel * distance
    if disc < 0:
        return math.inf
    return (speed - math.sqrt(disc)) / decel
