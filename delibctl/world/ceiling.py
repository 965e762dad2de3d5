"""The reachability ceiling: could any admissible goalie motion touch the ball at all?

A bound, not a goalie. Until the ball first touches the goalie its path does not depend on the
goalie, so the robot-free path decides it. A goalie that starts at rest at its guard position,
never exceeds ``robot_max_speed`` nor ``robot_max_acceleration`` and keeps its centre inside
its box has, ``t`` seconds in, moved at most ``D(t)`` (full acceleration from rest, then full
speed, never braking). It can touch the ball at ``t`` only if the ball's centre is then within
the contact radius of the box and within ``D(t)`` plus the contact radius of the guard position.
If that holds at no instant before the trial ends, no goalie of ours could have touched the
ball: the trial is out of reach for every selector, perfect prediction included. The test is
made on the path's samples with a tick's worth of margin in time and in the ball's travel, so
it can only over-count the reachable trials (an upper bound, as a ceiling must be).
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

    ``positions`` is the robot-free path up to the trial's end (its last entry the end). A touch
    between samples ``i`` and ``i + 1`` is covered by testing sample ``i`` against the goalie's
    reach at ``(i + 1) * tick`` with the ball's greatest travel in a tick as margin (before any
    touch its speed never exceeds the kick's, ``speed_max``: bounces and rolling only slow it).
    """
    x_lo, x_hi, y_lo, y_hi = goalie_box(w)
    gx, gy = guard_position(w)
    margin = contact_radius(w) + w.speed_max * tick
    vmax, amax = w.robot_max_speed, w.robot_max_acceleration
    for i, (x, y) in enumerate(positions):
        # Distance from the ball's centre to the goalie's box.
        dx = x_lo - x if x < x_lo else (x - x_hi if x > x_hi else 0.0)
        dy = y_lo - y if y < y_lo else (y - y_hi if y > y_hi else 0.0)
        if math.hypot(dx, dy) > margin:
            continue
        if math.hypot(x - gx, y - gy) <= max_travel((i + 1) * tick, vmax, amax) + margin:
            return True
    return False
