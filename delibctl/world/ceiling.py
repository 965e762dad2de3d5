"""The reachability ceiling: could any admissible goalie motion touch the ball at all?

A bound, not a goalie. Until the ball first touches the goalie its path does not depend on the
goalie, so the robot-free path decides it. A goalie that starts at rest at its guard position,
never exceeds ``robot_max_speed`` nor ``robot_max_acceleration`` and keeps its centre inside
its box has, ``t`` seconds in, moved at most ``D(t)`` (full acceleration from rest, then full
speed, never braking). It can touch the ball at ``t`` only if the ball's centre is then within
the contact radius of the box and within ``D(t)`` plus the contact radius of the guard position.
If that holds at no instant before the trial ends, no goalie of ours could have touched the
ball: the trial is out of reach for every selector, perfect prediction included. The test is
made on the path's samples with a margin of half the distance the ball moves between two of
them, so it can only over-count the reachable trials (an upper bound, as a ceiling must be).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from delibctl.config import WorldConfig
from delibctl.world.layout import contact_radius, goalie_box, guard_position

Vec = tuple[float, float]


def max_travel(t: float, vmax: float, amax: float) -> float:
    """The farthest a body at rest can be ``t`` s later with speed <= vmax, acceleration <= amax."""
    ramp = vmax / amax
    if t <= ramp:
        return 0.5 * amax * t * t
    return 0.5 * amax * ramp * ramp + vmax * (t - ramp)


def reachable(positions: Sequence[Vec], tick: float, w: WorldConfig) -> bool:
    """Whether any admissible goalie motion could touch a ball at ``positions[i]`` at ``i * tick``.

    ``positions`` is the robot-free path up to the trial's end (its last entry the end).
    """
    x_lo, x_hi, y_lo, y_hi = goalie_box(w)
    gx, gy = guard_position(w)
    contact = contact_radius(w)
    vmax, amax = w.robot_max_speed, w.robot_max_acceleration
    previous: Vec | None = None
    for i, (x, y) in enumerate(positions):
        step = 0.0 if previous is None else math.hypot(x - previous[0], y - previous[1])
        previous = (x, y)
        if i + 1 < len(positions):
            nx, ny = positions[i + 1]
            step = max(step, math.hypot(nx - x, ny - y))
        margin = contact + 0.5 * step
        # Distance from the ball's centre to the goalie's box.
        dx = x_lo - x if x < x_lo else (x - x_hi if x > x_hi else 0.0)
        dy = y_lo - y if y < y_lo else (y - y_hi if y > y_hi else 0.0)
        if math.hypot(dx, dy) > margin:
            continue
        if math.hypot(x - gx, y - gy) <= max_travel(i * tick, vmax, amax) + margin:
            return True
    return False
