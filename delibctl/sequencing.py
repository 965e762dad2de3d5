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
        if self._pending is not None and t >= self._pending[0] - 1e-9:
            self._close()
            self.plan = self._pending[1]
            self._pending = None
            self._adopted_at, self._reached_at = t, None
        if self.plan is not None and t > self.plan.ball_time + self.cfg.control_period:
            self._close()  # monitoring: the moment has passed, the plan is spent
            self.plan = None
        target = self.plan.target if self.plan is not None else self.guard
        tx = min(max(target[0], self._x[0]), self._x[1])
        ty = min(max(target[1], self._y[0]), self._y[1])
        px, py = position
        dx, dy = tx - px, ty - py
        d = math.hypot(dx, dy)
        if self.plan is not None and self._reached_at is None and d < self.cfg.robot_radius / 2:
            self._reached_at = t
        a, vmax = self.cfg.robot_max_acceleration, self.cfg.robot_max_speed
        if d < 1e-4:
            return (0.0, 0.0)
        speed = min(vmax, BRAKE_MARGIN * math.sqrt(2 * a * d))
        vx, vy = dx / d * speed, dy / d * speed
        # Never command more speed towards an edge than can be shed before reaching it.
        vx = _edge_cap(vx, px, self._x, a)
        vy = _edge_cap(vy, py, self._y, a)
        return (vx, vy)


def _edge_cap(v: float, p: float, bounds: tuple[float, float], a: float) -> float:
    if v > 0:
        return min(v, BRAKE_MARGIN * math.sqrt(2 * a * max(bounds[1] - p, 0.0)))
    if v < 0:
        return max(v, -BRAKE_MARGIN * math.sqrt(2 * a * max(p - bounds[0], 0.0)))
    return v
