"""The sequencing layer (Figure 3): realise plans under the goalie's limits and monitor them.

A plan handed down by the deliberative layer takes effect only once its modelled compute time
has passed in simulated time; until then the goalie keeps executing the previous one. Without a
plan it returns to its guard position. Each control tick it sets a velocity setpoint that
brakes in time for the target and for the field's edges; the engine caps the acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from delibctl.config import WorldConfig
from delibctl.deliberation.base import InterceptionPlan
from delibctl.world.layout import guard_position

Vec = tuple[float, float]

BRAKE_MARGIN = 0.9  # command 90% of the speed that would just stop at the target


@dataclass(frozen=True, slots=True)
class PlanReport:
    """What monitoring saw of one plan: whether the goalie got there before the ball."""

    target: Vec
    adopted_at: float
    ball_time: float
    reached_at: float | None

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        # Constructor arguments: cheaper to pickle than the dataclass default (docs/performance.md).
        return (PlanReport, (self.target, self.adopted_at, self.ball_time, self.reached_at))


class Sequencer:
    def __init__(self, cfg: WorldConfig) -> None:
        self.cfg = cfg
        self.guard = guard_position(cfg)
        self.plan: InterceptionPlan | None = None
        self._pending: tuple[float, InterceptionPlan | None] | None = None
        self._adopted_at = 0.0
        self._reached_at: float | None = None
        self.reports: list[PlanReport] = []
        r = cfg.robot_radius
        self._x = (r, cfg.field_width - r)
        self._y = (cfg.goal_depth + r, cfg.field_length - r)
        # Constants of tick(), which runs every control period (see docs/performance.md).
        self._period = cfg.control_period
        self._reach = cfg.robot_radius / 2
        self._two_a = 2 * cfg.robot_max_acceleration
        self._vmax = cfg.robot_max_speed

    def submit(self, plan: InterceptionPlan | None, effective_at: float, conclusive: bool = True) -> None:
        """A new deliberation's outcome; it replaces the current plan at ``effective_at``.

        An inconclusive deliberation without a plan (its prediction stopped at a collision it
        could not reason through) says nothing about the goal, so the current plan stays.
        """
        if plan is None and not conclusive:
            return
        self._pending = (effective_at, plan)

    def _close(self) -> None:
        if self.plan is not None:
            self.reports.append(PlanReport(self.plan.target, self._adopted_at, self.plan.ball_time, self._reached_at))

    def finish(self) -> None:
        self._close()
        self.plan = None

    def tick(self, t: float, position: Vec) -> Vec:
        """The velocity setpoint for the next control period."""
        pending = self._pending
        if pending is not None and t >= pending[0] - 1e-9:
            self._close()
            self.plan = pending[1]
            self._pending = None
            self._adopted_at, self._reached_at = t, None
        plan = self.plan
        if plan is not None and t > plan.ball_time + self._period:
            self._close()  # monitoring: the moment has passed, the plan is spent
            self.plan = plan = None
        # The arithmetic of this method is kept operation for operation (bit-identical setpoints);
        # only lookups are hoisted: it runs every control tick.
        tx, ty = plan.target if plan is not None else self.guard
        x0, x1 = self._x
        y0, y1 = self._y
        if x0 > tx:
            tx = x0
        if x1 < tx:
            tx = x1
        if y0 > ty:
            ty = y0
        if y1 < ty:
            ty = y1
        px, py = position
        dx, dy = tx - px, ty - py
        d = math.hypot(dx, dy)
        if plan is not None and self._reached_at is None and d < self._reach:
            self._reached_at = t
        if d < 1e-4:
            return (0.0, 0.0)
        two_a = self._two_a
        speed = BRAKE_MARGIN * math.sqrt(two_a * d)
        if speed > self._vmax:
            speed = self._vmax
        vx, vy = dx / d * speed, dy / d * speed
        # Never command more speed towards an edge than can be shed before reaching it.
        if vx > 0:
            cap = BRAKE_MARGIN * math.sqrt(two_a * (x1 - px if x1 - px > 0.0 else 0.0))
            if cap < vx:
                vx = cap
        elif vx < 0:
            cap = -BRAKE_MARGIN * math.sqrt(two_a * (px - x0 if px - x0 > 0.0 else 0.0))
            if cap > vx:
                vx = cap
        if vy > 0:
            cap = BRAKE_MARGIN * math.sqrt(two_a * (y1 - py if y1 - py > 0.0 else 0.0))
            if cap < vy:
                vy = cap
        elif vy < 0:
            cap = -BRAKE_MARGIN * math.sqrt(two_a * (py - y0 if py - y0 > 0.0 else 0.0))
            if cap > vy:
                vy = cap
        return (vx, vy)
