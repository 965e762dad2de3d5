"""Ray casts against the static scene: what perception and the predictors may ask the world.

A swept-circle cast (radius = ball radius) finds where the ball's centre would be when it first
touches a wall, a player or the goal area moving straight from a point. The goalie itself is
never an obstacle to these casts.
"""

from __future__ import annotations

from dataclasses import dataclass

import pymunk

from delibctl.world.simulator import GOAL, KIND, OBSTACLES, PLAYER, WALL

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Hit:
    distance: float  # how far the ball centre travels before contact
    centre: Vec  # ball centre at contact
    normal: Vec  # surface normal, out of the obstacle
    kind: str  # "wall", "player" or "goal"


class Scene:
    """Read-only queries on a world's static shapes."""

    __slots__ = ("_space", "_radius", "_filters")

    def __init__(self, space: pymunk.Space, ball_radius: float) -> None:
        self._space = space
        self._radius = ball_radius
        self._filters = {
            mask: pymunk.ShapeFilter(mask=mask)
            for mask in (OBSTACLES, WALL, PLAYER, WALL | PLAYER, GOAL)
        }

    def first_hit(self, start: Vec, direction: Vec, distance: float, mask: int = OBSTACLES) -> Hit | None:
        """The first obstacle (of ``mask``) the ball meets within ``distance`` along ``direction``.

        Contacts the ball is already leaving (it touches a wall and moves away) are skipped.
        """
        if distance <= 0:
            return None
        sx, sy = start
        dx, dy = direction
        end = (sx + dx * distance, sy + dy * distance)
        shape_filter = self._filters[mask]
        # Fast path: the engine's nearest hit (one query, one result object). It is the answer
        # unless the ball is leaving that contact; only then are all hits listed and filtered.
        # Both walk the same tree in the same order and keep the first least alpha, so the
        # result is the same hit either way.
        best: pymunk.SegmentQueryInfo | None = self._space.segment_query_first(start, end, self._radius, shape_filter)
        if best is None:
            return None
        n = best.normal
        if n.x * dx + n.y * dy >= 0.0:
            best = None
            for info in self._space.segment_query(start, end, self._radius, shape_filter):
                n = info.normal
                if n.x * dx + n.y * dy >= 0.0:
                    continue  # touching but moving away, or grazing
                if best is None or info.alpha < best.alpha:
                    best = info
            if best is None:
                return None
        a = best.alpha * distance
        n = best.normal
        return Hit(a, (sx + dx * a, sy + dy * a), (n.x, n.y), KIND[best.shape.collision_type])
