"""Predicted ball paths: straight legs under constant rolling deceleration, joined at collisions.

Every predictor reasons the same way between collisions (the ball rolls straight and slows at
the known rate); they differ only in what they believe happens *at* a collision. A chain
reasons through at most ``links`` collisions: at the next one it can predict no further, so
its prediction for any later time is that contact point (Figure 6's "no further prediction").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from delibctl.world.rolling import time_to, travel
from delibctl.world.scene import Scene

Vec = tuple[float, float]

# What a predictor believes a collision does: (incoming velocity, normal, kind) -> outgoing.
Response = Callable[[Vec, Vec, str], Vec]


@dataclass(frozen=True, slots=True)
class Leg:
    """Straight motion from ``start`` at time ``t0`` (relative to the observation)."""

    start: Vec
    direction: Vec
    speed: float
    t0: float
    length: float
    duration: float
    end: str  # "wall", "player", "goal", "stop" or "horizon"

    @property
    def finish(self) -> Vec:
        return (self.start[0] + self.direction[0] * self.length, self.start[1] + self.direction[1] * self.length)

    def at(self, t: float, decel: float) -> Vec:
        s = min(travel(self.speed, decel, t - self.t0), self.length)
        return (self.start[0] + self.direction[0] * s, self.start[1] + self.direction[1] * s)


@dataclass(frozen=True, slots=True)
class Chain:
    """A predicted path: legs[i] is the motion after i collisions."""

    legs: tuple[Leg, ...]
    decel: float

    @property
    def collisions(self) -> int:
        """Collisions reasoned through (contacts the chain continued past)."""
        return len(self.legs) - 1

    @property
    def reaches_goal(self) -> bool:
        return self.legs[-1].end == "goal"

    @property
    def truncated(self) -> bool:
        """Whether the chain stopped at a collision it could not reason through."""
        return self.legs[-1].end in ("wall", "player")

    def prefix(self, links: int) -> "Chain":
        """The chain a predictor allowed only ``links`` collisions would have produced."""
        if links + 1 >= len(self.legs):
            return self  # immutable: the whole chain is its own prefix
        return Chain(self.legs[: links + 1], self.decel)

    def position(self, t: float) -> Vec:
        """Predicted ball centre ``t`` seconds after the observation."""
        for leg in self.legs:
            if t < leg.t0 + leg.duration:
                return leg.at(t, self.decel)
        return self.legs[-1].finish

    def positions(self, ts: tuple[float, ...]) -> list[Vec]:
        """:meth:`position` at each of the increasing times ``ts``, the same values, walking the
        legs once (evaluation scores every prediction at 40 instants of its horizon)."""
        legs, decel = self.legs, self.decel
        last = len(legs) - 1
        j, leg = 0, legs[0]
        end = leg.t0 + leg.duration
        out: list[Vec] = []
        for t in ts:
            # The first leg that has not ended by t, as position() finds it: leg ends increase
            # along a chain, so it never lies before the one found for an earlier t.
            while not t < end:
                if j == last:
                    break
                j += 1
                leg = legs[j]
                end = leg.t0 + leg.duration
            if t < end:
                s = travel(leg.speed, decel, t - leg.t0)
                if s > leg.length:  # min(s, length) as Leg.at takes it, without the call
                    s = leg.length
                out.append((leg.start[0] + leg.direction[0] * s, leg.start[1] + leg.direction[1] * s))
            else:
                out.append(legs[-1].finish)
        return out

    @property
    def goal_time(self) -> float | None:
        """When the predicted path enters the goal area, or None if it does not."""
        last = self.legs[-1]
        return last.t0 + last.duration if last.end == "goal" else None

    def samples(self, spacing: float) -> Iterator[tuple[float, float, float]]:
        """(t, x, y) every ``spacing`` metres along the path, for the interception planner."""
        for leg in self.legs:
            if leg.length <= 0:
                continue
            n = max(1, int(leg.length / spacing))
            for i in range(n + 1):
                s = leg.length * i / n
                t = time_to(leg.speed, self.decel, s)
                if not math.isfinite(t):
                    t = leg.speed / self.decel
                yield (leg.t0 + t, leg.start[0] + leg.direction[0] * s, leg.start[1] + leg.direction[1] * s)

    def samples_in(
        self, spacing: float, box: tuple[float, float, float, float]
    ) -> Iterator[tuple[float, float, float]]:
        """The :meth:`samples` inside ``box`` = (x_lo, x_hi, y_lo, y_hi), bounds included.

        The same points with the same values in the same order; the ones outside are never
        computed (only the defence band matters to the planner, a small part of the path).
        """
        x_lo, x_hi, y_lo, y_hi = box
        decel = self.decel
        for leg in self.legs:
            length = leg.length
            if length <= 0:
                continue
            n = max(1, int(length / spacing))
            (sx, sy), (dx, dy) = leg.start, leg.direction
            i0, i1 = _index_range(sy, dy, y_lo, y_hi, n, length)
            j0, j1 = _index_range(sx, dx, x_lo, x_hi, n, length)
            for i in range(max(i0, j0), min(i1, j1) + 1):
                s = length * i / n
                y = sy + dy * s
                if not y_lo <= y <= y_hi:
                    continue
                x = sx + dx * s
                if not x_lo <= x <= x_hi:
                    continue
                t = time_to(leg.speed, decel, s)
                if not math.isfinite(t):
                    t = leg.speed / decel
                yield (leg.t0 + t, x, y)

    def points(self) -> tuple[Vec, ...]:
        return (self.legs[0].start,) + tuple(leg.finish for leg in self.legs)


def _index_range(p0: float, dp: float, lo: float, hi: float, n: int, length: float) -> tuple[int, int]:
    """Sample indices i in 0..n whose point p0 + dp * (length * i / n) may lie in [lo, hi].

    A superset (one index of margin each side, far more than rounding can move a point), so
    the caller's exact test decides; (0, -1) when no index can.
    """
    if dp == 0.0:
        return (0, n) if lo - 1e-9 <= p0 <= hi + 1e-9 else (0, -1)
    a = (lo - p0) / dp * n / length
    b = (hi - p0) / dp * n / length
    if a > b:
        a, b = b, a
    if b < -1.0 or a > n + 1.0:
        return (0, -1)
    i0 = 0 if a < 1.0 else int(a) - 1
    i1 = n if b > n - 2.0 else int(b) + 2
    return (i0, i1)


def predict_chain(
    scene: Scene,
    position: Vec,
    velocity: Vec,
    links: int,
    respond: Response,
    decel: float,
    horizon: float,
    stop_speed: float,
) -> Chain:
    """Roll the ball forward, reasoning through up to ``links`` collisions with ``respond``."""
    legs: list[Leg] = []
    pos, vel, t0 = position, velocity, 0.0
    while True:
        speed = math.hypot(*vel)
        if speed < stop_speed:
            legs.append(Leg(pos, (0.0, 0.0), 0.0, t0, 0.0, math.inf, "stop"))
            break
        direction = (vel[0] / speed, vel[1] / speed)
        remaining = horizon - t0
        reach = travel(speed, decel, remaining)
        hit = scene.first_hit(pos, direction, reach)
        if hit is None:
            stops = speed / decel <= remaining
            end = "stop" if stops else "horizon"
            legs.append(Leg(pos, direction, speed, t0, reach, speed / decel if stops else remaining, end))
            break
        duration = time_to(speed, decel, hit.distance)
        legs.append(Leg(pos, direction, speed, t0, hit.distance, duration, hit.kind))
        if hit.kind == "goal" or len(legs) > links:
            break
        v_hit = math.sqrt(max(speed * speed - 2 * decel * hit.distance, 0.0))
        vel = respond((direction[0] * v_hit, direction[1] * v_hit), hit.normal, hit.kind)
        # Start the next leg a hair off the surface so the cast does not re-find this contact.
        pos = (hit.centre[0] + hit.normal[0] * 1e-6, hit.centre[1] + hit.normal[1] * 1e-6)
        t0 += duration
    return Chain(tuple(legs), decel)
