"""The sequencing layer (Figure 3): realise plans under the goalie's limits and monitor them.

A plan handed down by the deliberative layer takes effect only once its modelled compute time
has passed in simulated time; until then the goalie keeps executing the previous one. A plan is
held until the ball has passed its point. Without a plan the goalie shadows the ball: it stands
on the line from the ball to the goal (the behavioural layer's reactive fallback). Each control
tick it sets a velocity setpoint that brakes in time for the target (unless the plan says the
ball gets there first) and for the edges of its box; the engine caps the acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from delibctl.config import WorldConfig
from delibctl.deliberation.base import Deliberation, InterceptionPlan
from delibctl.world.field import contact_radius, goal_centre, goal_rect, goalie_box, guard_position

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


@dataclass(frozen=True, slots=True)
class Intent:
    """Where the goalie would head if a deliberation were handed down now, and from when (s
    after the observation): its plan once its modelled time has passed, or the fallback the
    sequencing layer puts in its place (what the ``plan`` evaluation measure scores)."""

    target: Vec
    start: float


class _Pending(NamedTuple):
    """A submitted plan waiting for its moment (None: the goalie is to shadow the ball then)."""

    at: float  # s, when it takes effect
    plan: InterceptionPlan | None


class Sequencer:
    def __init__(self, cfg: WorldConfig) -> None:
        self.cfg = cfg
        self.guard = guard_position(cfg)
        self.plan: InterceptionPlan | None = None
        self._pending: _Pending | None = None
        self._adopted_at = 0.0
        self._reached_at: float | None = None
        self._gap = math.inf  # ball-to-target distance at the last tick (has the ball passed?)
        self.reports: list[PlanReport] = []
        x0, x1, y0, y1 = goalie_box(cfg)
        self._x = (x0, x1)
        self._y = (y0, y1)
        gx0, _, gx1, _ = goal_rect(cfg)
        self._goal = goal_centre(cfg)
        self._mouth = (gx0, gx1)
        # Constants of tick(), which runs every control period (see docs/performance.md).
        self._reach = cfg.robot_radius / 2
        self._contact = contact_radius(cfg)
        self._two_a = 2 * cfg.robot_max_acceleration
        self._vmax = cfg.robot_max_speed

    def submit(self, plan: InterceptionPlan | None, effective_at: float, conclusive: bool = True) -> None:
        """A new deliberation's outcome; it replaces the current plan at ``effective_at``.

        An inconclusive deliberation without a plan (its prediction stopped at a collision it
        could not reason through) says nothing about the goal, so the current plan stays (and
        with none, the goalie keeps shadowing the ball).
        """
        if plan is None and not conclusive:
            return
        self._pending = _Pending(effective_at, plan)

    def intent(self, d: Deliberation, t: float, ball: Vec) -> Intent:
        """What :meth:`submit` would make of ``d`` (deliberated at ``t``, the ball at ``ball``).

        A plan is followed once its modelled time has passed. An inconclusive deliberation
        leaves the plan in force (or the one waiting to take effect); with none, and for a
        conclusive deliberation with no plan, the goalie shadows the ball, here from where the
        ball is at ``t``.
        """
        delay = d.modelled_ms / 1000.0
        if d.plan is not None:
            return Intent(d.plan.target, delay)
        if not d.conclusive:
            if self._pending is not None and self._pending.plan is not None:
                return Intent(self._pending.plan.target, max(0.0, self._pending.at - t))
            if self._pending is None and self.plan is not None:
                return Intent(self.plan.target, 0.0)
            delay = 0.0 if self._pending is None else max(0.0, self._pending.at - t)
        return Intent(self._clamp(self.shadow(ball)), delay)

    def held(self, ball: Vec) -> Vec:
        """Where the goalie is heading now: the plan in force, or its shadow of ``ball``."""
        return self.plan.target if self.plan is not None else self._clamp(self.shadow(ball))

    def _clamp(self, point: Vec) -> Vec:
        (x0, x1), (y0, y1) = self._x, self._y
        return (min(max(point[0], x0), x1), min(max(point[1], y0), y1))

    def _close(self) -> None:
        if self.plan is not None:
            self.reports.append(PlanReport(self.plan.target, self._adopted_at, self.plan.ball_time, self._reached_at))

    def hold(self, point: Vec) -> None:
        """Stand at ``point`` from now on (after the touch: the goalie stops where it met the
        ball, braking for the edges of its box as ever)."""
        self._close()
        self._pending = None
        self.plan = InterceptionPlan(point, math.inf)  # never spent: its moment never passes

    def finish(self) -> None:
        self._close()
        self.plan = None

    def shadow(self, ball: Vec) -> Vec:
        """The behavioural layer's fallback: stand on the line from the ball to the goal's centre.

        The point of that line at the guard position's depth (the goalie covers the straight
        shot from where the ball is now), kept within the goal mouth's width.
        """
        bx, by = ball
        gx, gy = self._goal
        line = self.guard[1]
        if by > line + 1e-9:
            x = bx + (gx - bx) * (by - line) / (by - gy)
        else:
            x = bx
        lo, hi = self._mouth
        return (lo if x < lo else (hi if x > hi else x), line)

    def tick(self, t: float, position: Vec, ball: Vec, velocity: Vec | None = None) -> Vec:
        """The velocity setpoint for the next control period.

        ``position`` and ``velocity`` are the goalie's, ``ball`` the ball's position. With the
        goalie's velocity known, braking for an edge of its box takes the whole acceleration:
        while the goalie moves towards an edge faster than it could shed before reaching it,
        the other axis keeps its current speed (the engine caps the acceleration of the
        velocity as a whole, so a change on the other axis would take a share of the braking).
        """
        pending = self._pending
        if pending is not None and t >= pending.at - 1e-9:
            self._close()
            self.plan = pending.plan
            self._pending = None
            self._adopted_at, self._reached_at, self._gap = t, None, math.inf
        plan = self.plan
        if plan is not None:
            # Monitoring: hold the point until the ball has passed it (its moment is over and
            # the ball is moving away from the point, out of touch), then the plan is spent.
            gap = math.hypot(ball[0] - plan.target[0], ball[1] - plan.target[1])
            if t > plan.ball_time and gap > self._gap and gap > self._contact:
                self._close()
                self.plan = plan = None
            else:
                self._gap = gap
        tx, ty = plan.target if plan is not None else self.shadow(ball)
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
        if plan is not None and plan.rush and self._reached_at is None:
            speed = self._vmax  # the ball gets there first: no braking for the target until there
        else:
            speed = BRAKE_MARGIN * math.sqrt(two_a * d)
            if speed > self._vmax:
                speed = self._vmax
        vx, vy = dx / d * speed, dy / d * speed
        # Never command more speed towards an edge than can be shed before reaching it. Only
        # the edges the command or the goalie's own motion head for are worked out (the others
        # can never bind: a cap of +-inf); this runs every control tick.
        ux, uy = velocity if velocity is not None else (0.0, 0.0)
        inf = math.inf
        right = BRAKE_MARGIN * math.sqrt(two_a * (x1 - px if x1 - px > 0.0 else 0.0)) if vx > 0 or ux > 0 else inf
        left = -BRAKE_MARGIN * math.sqrt(two_a * (px - x0 if px - x0 > 0.0 else 0.0)) if vx < 0 or ux < 0 else -inf
        up = BRAKE_MARGIN * math.sqrt(two_a * (y1 - py if y1 - py > 0.0 else 0.0)) if vy > 0 or uy > 0 else inf
        down = -BRAKE_MARGIN * math.sqrt(two_a * (py - y0 if py - y0 > 0.0 else 0.0)) if vy < 0 or uy < 0 else -inf
        if vx > right:
            vx = right
        elif vx < left:
            vx = left
        if vy > up:
            vy = up
        elif vy < down:
            vy = down
        if velocity is not None:
            # The goalie itself moving faster towards an edge than it could shed: that axis
            # takes the whole acceleration, the other keeps its current speed.
            brake_x = ux > right or ux < left
            brake_y = uy > up or uy < down
            if brake_y and not brake_x:
                vx = ux
            elif brake_x and not brake_y:
                vy = uy
        return (vx, vy)
