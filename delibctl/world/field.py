"""A trial's scene: where the players stand and how the ball is kicked (pure, no physics).

The field spans x in [0, field_width], y in [0, field_length]; the goal area is the rectangle
``goal_rect`` on the y = 0 wall. The ball starts ``start_distance`` in front of the goal area
and is aimed at a uniform point of the goal mouth widened by ``aim_widen`` on each side, so most
kicks threaten the goal directly and the rest reach it, if at all, off a wall or a player.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delibctl.config import WorldConfig

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything random about one trial, drawn from its seed."""

    seed: int
    players: tuple[Vec, ...]
    ball_position: Vec
    ball_velocity: Vec

    @property
    def ball_speed(self) -> float:
        return math.hypot(*self.ball_velocity)


def goal_rect(cfg: WorldConfig) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of the goal area."""
    half = cfg.goal_width / 2
    mid = cfg.field_width / 2
    return (mid - half, 0.0, mid + half, cfg.goal_depth)


def guard_position(cfg: WorldConfig) -> Vec:
    """Where the goalie waits when it has no plan: centred, just in front of the goal area."""
    return (cfg.field_width / 2, cfg.goal_depth + cfg.robot_radius + cfg.guard_offset)


def goal_centre(cfg: WorldConfig) -> Vec:
    """The middle of the goal area's front edge (the goal mouth)."""
    x0, _, x1, y1 = goal_rect(cfg)
    return ((x0 + x1) / 2, y1)


def contact_radius(w: WorldConfig) -> float:
    """Centre distance at which the goalie touches the ball."""
    return w.robot_radius + w.ball_radius


def goalie_box(w: WorldConfig) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi): where the goalie's centre may be (the defence band, clamped)."""
    r = w.robot_radius
    return (r, w.field_width - r, w.goal_depth + r, w.goal_depth + w.defence_band)


def draw_scenario(cfg: WorldConfig, seed: int, rng: np.random.Generator) -> Scenario:
    """Draw the ball kick and then place players clear of everything (rejection sampling)."""
    y0 = cfg.goal_depth + cfg.start_distance
    x0 = float(rng.uniform(cfg.start_margin, cfg.field_width - cfg.start_margin))
    gx0, _, gx1, _ = goal_rect(cfg)
    aim_x = float(rng.uniform(gx0 - cfg.aim_widen, gx1 + cfg.aim_widen))
    aim = (aim_x, cfg.goal_depth)
    speed = float(rng.uniform(cfg.speed_min, cfg.speed_max))
    heading = math.atan2(aim[1] - y0, aim[0] - x0)
    velocity = (speed * math.cos(heading), speed * math.sin(heading))
    players = place_players(cfg, rng, (x0, y0))
    return Scenario(seed=seed, players=players, ball_position=(x0, y0), ball_velocity=velocity)


def place_players(cfg: WorldConfig, rng: np.random.Generator, ball: Vec) -> tuple[Vec, ...]:
    r = cfg.player_radius
    gap = cfg.player_clearance
    guard = guard_position(cfg)
    lo_y = cfg.goal_depth + cfg.player_goal_margin + r
    keep_out = [(ball, cfg.ball_radius), (guard, cfg.robot_radius)]
    placed: list[Vec] = []
    for _ in range(cfg.players):
        for _attempt in range(10_000):
            p = (
                float(rng.uniform(r + gap, cfg.field_width - r - gap)),
                float(rng.uniform(lo_y, cfg.field_length - r - gap)),
            )
            clear = all(math.dist(p, q) >= 2 * r + gap for q in placed) and all(
                math.dist(p, c) >= r + rad + gap for c, rad in keep_out
            )
            if clear:
                placed.append(p)
                break
        else:
            raise ValueError("cannot place the players without overlap: the field is too full")
    return tuple(placed)


def threatens_goal(cfg: WorldConfig, scenario: Scenario) -> bool:
    """Whether the kick's straight line (ignoring players) reaches the goal mouth."""
    (x0, y0), (vx, vy) = scenario.ball_position, scenario.ball_velocity
    if vy >= 0:
        return False
    t = (cfg.goal_depth - y0) / vy
    x = x0 + vx * t
    gx0, _, gx1, _ = goal_rect(cfg)
    return gx0 - cfg.ball_radius <= x <= gx1 + cfg.ball_radius
