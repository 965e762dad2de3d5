"""The problem features (Figure 9): what the preprocessor measures of a percept, each in bins.

A feature is a class registered under its name in :data:`delibctl.registry.FEATURES` (the
built-ins below exactly as a plugin's, through the entry-point group ``delibctl.features``).
It is built from the perception and world settings by ``cls.build(perception, world)``; its
``values`` name its bins in order, ``measure(percept)`` says which bin a percept falls in, and
``settings()`` is what fixes those bins (edges, lookahead): the part of a profile set's
provenance that would silently change the meaning of a class if it changed.

Impending collisions are swept-circle ray casts along the ball's velocity over the distance it
rolls in ``lookahead`` seconds (1.0 s by default, chosen on the tuning seeds: far enough to
flag a collision before it changes where the goalie must be, see docs/decisions.md). The casts
are made once per percept, by whichever feature asks first (:class:`Percept`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from delibctl.config import PerceptionConfig, WorldConfig
from delibctl.world.field import goal_centre
from delibctl.world.rolling import time_to, travel
from delibctl.world.scene import Scene
from delibctl.world.simulator import GOAL, PLAYER, WALL, Observation


class Percept:
    """One observation as the features see it: the ball's motion, the robot, and (computed on
    first use) which kinds of obstacle the ball meets within the lookahead."""

    __slots__ = ("obs", "speed", "_scene", "_world", "_lookahead", "_hits")

    def __init__(self, obs: Observation, scene: Scene, world: WorldConfig, lookahead: float) -> None:
        self.obs = obs
        self.speed = math.hypot(*obs.ball_velocity)
        self._scene, self._world, self._lookahead = scene, world, lookahead
        self._hits: dict[int, bool] | None = None

    def impending(self, kind: int) -> bool:
        """Whether the ball rolling on meets an obstacle of ``kind`` (WALL, PLAYER) first of all
        within the lookahead; the goal area ends the trial, so nothing behind it is met."""
        if self._hits is None:
            self._hits = {WALL: False, PLAYER: False}
            if self.speed > 0:
                (bx, by), (vx, vy) = self.obs.ball_position, self.obs.ball_velocity
                reach = travel(self.speed, self._world.rolling_deceleration, self._lookahead)
                direction = (vx / self.speed, vy / self.speed)
                goal = self._scene.first_hit((bx, by), direction, reach, GOAL)
                if goal is not None:
                    reach = goal.distance
                for k in (WALL, PLAYER):
                    self._hits[k] = self._scene.first_hit((bx, by), direction, reach, k) is not None
        return self._hits.get(kind, False)


class ProblemFeature:
    """A feature: its bins' names, and which bin a percept is in. Subclass and register."""

    values: ClassVar[tuple[str, ...]]  # the bins' names: a class's label is made of them

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> ProblemFeature:
        return cls()

    def settings(self) -> dict[str, Any]:
        """What fixes the bins besides their names (JSON values); part of the provenance."""
        return {}

    def measure(self, percept: Percept) -> int:
        raise NotImplementedError

    def raw(self, percept: Percept) -> float:
        """The measurement behind the bin (issue 29: what a learner of the classes reads; the
        samples store it): by default the bin's index, a built-in says its quantity."""
        return float(self.measure(percept))


def _bin(value: float, edges: tuple[float, ...]) -> int:
    return sum(1 for e in edges if value >= e)


class Distance(ProblemFeature):
    """Ball to robot: short < 1 m <= medium < 2 m <= far (the paper's edges)."""

    values = ("short", "medium", "far")

    def __init__(self, edges: tuple[float, float]) -> None:
        self.edges = edges

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> Distance:
        return cls(perception.distance_edges)

    def settings(self) -> dict[str, Any]:
        return {"edges_m": list(self.edges)}

    def measure(self, percept: Percept) -> int:
        return _bin(self.raw(percept), self.edges)

    def raw(self, percept: Percept) -> float:
        """Ball to robot, m."""
        (bx, by), (rx, ry) = percept.obs.ball_position, percept.obs.robot_position
        return math.hypot(bx - rx, by - ry)


class Speed(ProblemFeature):
    """The ball's speed: slow < 2 m/s <= medium < 5 m/s <= fast (edges chosen on the tuning seeds)."""

    values = ("slow", "medium", "fast")

    def __init__(self, edges: tuple[float, float]) -> None:
        self.edges = edges

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> Speed:
        return cls(perception.speed_edges)

    def settings(self) -> dict[str, Any]:
        return {"edges_m_per_s": list(self.edges)}

    def measure(self, percept: Percept) -> int:
        return _bin(percept.speed, self.edges)

    def raw(self, percept: Percept) -> float:
        """The ball's speed, m/s."""
        return percept.speed


class _Impending(ProblemFeature):
    kind: ClassVar[int]

    def __init__(self, lookahead: float) -> None:
        self.lookahead = lookahead

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> _Impending:
        return cls(perception.lookahead)

    def settings(self) -> dict[str, Any]:
        return {"lookahead_s": self.lookahead}

    def measure(self, percept: Percept) -> int:
        return int(percept.impending(self.kind))


class WallCollision(_Impending):
    """An impending collision with a wall."""

    values = ("no-wall", "wall")
    kind = WALL


class ObjectCollision(_Impending):
    """An impending collision with an object (another player)."""

    values = ("no-object", "object")
    kind = PLAYER


class Arrival(ProblemFeature):
    """How soon the ball, rolling straight on, comes where the goalie could touch it (issue 26:
    when the delay of a deliberation matters): soon < edges[0] s <= later < edges[1] s <= not
    (never, or beyond the second edge). Straight-line, like the impending collisions: a
    collision on the way is the wall and object features' business."""

    values = ("soon", "later", "not-soon")

    def __init__(self, edges: tuple[float, float], box: tuple[float, float, float, float], decel: float) -> None:
        self.edges, self.box, self.decel = edges, box, decel

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> Arrival:
        from delibctl.deliberation.base import meeting_box

        return cls(perception.arrival_edges, meeting_box(world), world.rolling_deceleration)

    def settings(self) -> dict[str, Any]:
        return {"edges_s": list(self.edges), "box_m": list(self.box)}

    def measure(self, percept: Percept) -> int:
        t = self.time(percept)
        return _bin(t, self.edges)

    def raw(self, percept: Percept) -> float:
        """Seconds until the ball comes within reach (inf: never)."""
        return self.time(percept)

    def time(self, percept: Percept) -> float:
        """Seconds until the ball's straight path enters the goalie's meeting box (inf: never)."""
        (bx, by), (vx, vy) = percept.obs.ball_position, percept.obs.ball_velocity
        speed = percept.speed
        if speed <= 0:
            return math.inf
        x_lo, x_hi, y_lo, y_hi = self.box
        ux, uy = vx / speed, vy / speed
        lo, hi = 0.0, math.inf
        for p, u, a, b in ((bx, ux, x_lo, x_hi), (by, uy, y_lo, y_hi)):
            if abs(u) < 1e-12:
                if not a <= p <= b:
                    return math.inf
                continue
            s0, s1 = (a - p) / u, (b - p) / u
            lo, hi = max(lo, min(s0, s1)), min(hi, max(s0, s1))
        if lo > hi:
            return math.inf
        return time_to(speed, self.decel, lo)


class Direction(ProblemFeature):
    """Whether the ball is moving towards the goal mouth's centre (closing in, if not aimed)."""

    values = ("away", "towards")

    def __init__(self, goal: tuple[float, float]) -> None:
        self.goal = goal

    @classmethod
    def build(cls, perception: PerceptionConfig, world: WorldConfig) -> Direction:
        return cls(goal_centre(world))

    def settings(self) -> dict[str, Any]:
        return {"goal_centre_m": list(self.goal)}

    def measure(self, percept: Percept) -> int:
        (bx, by), (vx, vy) = percept.obs.ball_position, percept.obs.ball_velocity
        gx, gy = self.goal
        return int(vx * (gx - bx) + vy * (gy - by) > 0)

    def raw(self, percept: Percept) -> float:
        """The cosine of the angle between the ball's velocity and its line to the goal mouth's
        centre (> 0: towards, the bin's test; 0 for a ball at rest)."""
        (bx, by), (vx, vy) = percept.obs.ball_position, percept.obs.ball_velocity
        gx, gy = self.goal
        norm = percept.speed * math.hypot(gx - bx, gy - by)
        return (vx * (gx - bx) + vy * (gy - by)) / norm if norm > 0 else 0.0
