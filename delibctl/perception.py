"""The preprocessor: percepts -> the five problem features of Figure 9 -> one of 72 classes.

Impending collisions are swept-circle ray casts along the ball's velocity over the distance it
rolls in ``lookahead`` seconds (1.0 s by default, chosen on the tuning seeds: far enough to
flag a collision before it changes where the goalie must be, see docs/decisions.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from delibctl.config import PerceptionConfig, WorldConfig
from delibctl.world.layout import goal_centre
from delibctl.world.rolling import travel
from delibctl.world.scene import Scene
from delibctl.world.simulator import GOAL, PLAYER, WALL, Observation

DISTANCE = ("short", "medium", "far")
SPEED = ("slow", "medium", "fast")
FEATURES = ("distance", "speed", "wall", "object", "direction")
CLASS_COUNT = 3 * 3 * 2 * 2 * 2


@dataclass(frozen=True, slots=True)
class ProblemClass:
    """One valuation of the problem features (Figure 1); ``index`` runs 0..71."""

    distance: int  # 0 short, 1 medium, 2 far
    speed: int  # 0 slow, 1 medium, 2 fast
    wall: bool  # impending wall collision
    object: bool  # impending object (player) collision
    towards_goal: bool

    @property
    def index(self) -> int:
        return (((self.distance * 3 + self.speed) * 2 + self.wall) * 2 + self.object) * 2 + self.towards_goal

    @staticmethod
    def from_index(index: int) -> "ProblemClass":
        if not 0 <= index < CLASS_COUNT:
            raise ValueError(f"problem class index must be in 0..{CLASS_COUNT - 1}, got {index}")
        index, towards = divmod(index, 2)
        index, obj = divmod(index, 2)
        index, wall = divmod(index, 2)
        distance, speed = divmod(index, 3)
        return ProblemClass(distance, speed, bool(wall), bool(obj), bool(towards))

    @property
    def values(self) -> dict[str, str]:
        return {
            "distance": DISTANCE[self.distance],
            "speed": SPEED[self.speed],
            "wall": "wall" if self.wall else "no-wall",
            "object": "object" if self.object else "no-object",
            "direction": "towards" if self.towards_goal else "away",
        }

    @property
    def label(self) -> str:
        return "/".join(self.values.values())


def class_label(index: int) -> str:
    """A class's short name for figures: its five features in Figure 9's order, an absent
    collision shown as a dash so that the impending ones stand out.

    >>> class_label(ProblemClass(2, 2, True, False, True).index)
    'far·fast·wall·—·towards'
    """
    pc = ProblemClass.from_index(index)
    return "·".join((DISTANCE[pc.distance], SPEED[pc.speed], "wall" if pc.wall else "—",
                     "object" if pc.object else "—", "towards" if pc.towards_goal else "away"))


def _bin(value: float, edges: tuple[float, float]) -> int:
    return 0 if value < edges[0] else (1 if value < edges[1] else 2)


class Preprocessor:
    """Computes the problem class of an observation (needs only the static scene)."""

    def __init__(self, perception: PerceptionConfig, world: WorldConfig, scene: Scene) -> None:
        self.cfg = perception
        self.world = world
        self.scene = scene
        self.goal_centre = goal_centre(world)

    def classify(self, obs: Observation) -> ProblemClass:
        (bx, by), (vx, vy) = obs.ball_position, obs.ball_velocity
        rx, ry = obs.robot_position
        speed = math.hypot(vx, vy)
        wall = obj = False
        if speed > 0:
            reach = travel(speed, self.world.rolling_deceleration, self.cfg.lookahead)
            direction = (vx / speed, vy / speed)
            goal = self.scene.first_hit((bx, by), direction, reach, GOAL)
            if goal is not None:
                reach = goal.distance  # the trial ends in the goal area: nothing behind it is met
            wall = self.scene.first_hit((bx, by), direction, reach, WALL) is not None
            obj = self.scene.first_hit((bx, by), direction, reach, PLAYER) is not None
        gx, gy = self.goal_centre
        towards = vx * (gx - bx) + vy * (gy - by) > 0
        return ProblemClass(
            _bin(math.hypot(bx - rx, by - ry), self.cfg.distance_edges),
            _bin(speed, self.cfg.speed_edges),
            wall,
            obj,
            towards,
        )
