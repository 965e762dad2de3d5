"""The ball's true future, from one robot-free run of the same scene.

Until the ball first touches the goalie (which ends the trial) its path does not depend on the
goalie, so a single forward simulation without it is both the perfect goalie's knowledge and
the ground truth the oracle scores every arm against: far cheaper than copying the space each
cycle.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from delibctl.config import WorldConfig
from delibctl.world.field import Scenario
from delibctl.world.simulator import Snapshot, World

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Forecast:
    tick: float  # s between recorded positions
    positions: tuple[Vec, ...]  # ball centre at t = i * tick
    outcome: str  # how the trial would end with no goalie
    end_time: float
    steps: int  # physics steps the forecast took
    collisions: int
    # (first step, last step) of each contact that can turn the ball (World.contacts): between
    # them the path is straight, which the reachability ceiling uses (world/ceiling.py).
    contacts: tuple[tuple[int, int], ...]

    def at(self, t: float) -> Vec:
        i = min(max(int(round(t / self.tick)), 0), len(self.positions) - 1)
        return self.positions[i]

    @property
    def goal_time(self) -> float | None:
        return self.end_time if self.outcome == "goal" else None

    def window(self, t0: float, duration: float) -> list[Vec]:
        """The recorded positions from ``t0`` (rounded to a tick) over ``duration`` s, the last
        position repeated past the end."""
        i0 = int(round(t0 / self.tick))
        last = len(self.positions) - 1
        return [self.positions[min(i, last)] for i in range(i0, i0 + int(duration / self.tick + 1e-9) + 1)]

    def samples(self, t0: float) -> Iterator[tuple[float, float, float]]:
        """(t - t0, x, y) for every recorded instant after ``t0``."""
        start = int(t0 / self.tick) + 1
        for i in range(start, len(self.positions)):
            x, y = self.positions[i]
            yield (i * self.tick - t0, x, y)


@dataclass(frozen=True, slots=True)
class ForecastPath:
    """A forecast seen from an observation at ``t0``: the predictor-path interface."""

    forecast: Forecast
    t0: float

    def position(self, t: float) -> Vec:
        return self.forecast.at(self.t0 + t)


def forecast(cfg: WorldConfig, scenario: Scenario) -> Forecast:
    return _run(cfg, World(cfg, scenario, with_robot=False), [scenario.ball_position])


def continued(cfg: WorldConfig, scenario: Scenario, start: Snapshot, track: list[Vec]) -> Forecast | None:
    """The forecast of ``scenario``, continued from ``start`` (a snapshot of the trial's world
    taken at a control tick before the goalie's first touch, World.snapshot) rather than run
    from the scene's start: the same Forecast, field for field, for the steps after the
    snapshot only (tests/test_world.py). ``track``: the ball's position at every control tick
    of the trial so far (the trial's path up to the touch is the robot-free one). None where
    ``start`` is not at a tick of the forecast's own."""
    tick_steps = int(round(cfg.control_period / cfg.dt))
    ticks, off = divmod(start.steps, tick_steps)
    if off or len(track) <= ticks:
        return None
    return _run(cfg, World.robot_free(cfg, scenario, start), track[: ticks + 1])


def _run(cfg: WorldConfig, sim: World, positions: list[Vec]) -> Forecast:
    """Step the robot-free ``sim`` to its end, ``positions`` (the ball at every tick so far) extended."""
    sim.advance_tracking(int(round(cfg.control_period / cfg.dt)), positions)
    return Forecast(cfg.control_period, tuple(positions), sim.outcome or "timeout", sim.t, sim.steps,
                    sim.event_count, sim.contacts)


def touch_watch(w: WorldConfig, scenario: Scenario) -> float:
    """The squared distance of the ball's and goalie's centres within which a control tick may
    end in the goalie's first touch: their radii, what both can cover in one tick at most (the
    ball's speed does not grow before the touch, the goalie's is capped) and 2 cm. Only the cost
    depends on it: a touch in a tick begun farther apart re-runs the forecast whole."""
    vx, vy = scenario.ball_velocity
    reach = w.ball_radius + w.robot_radius + 0.02 + w.control_period * (math.hypot(vx, vy) + w.robot_max_speed)
    return reach * reach


def after_touch(w: WorldConfig, scenario: Scenario, world: World, track: list[Vec]) -> Forecast:
    """The robot-free forecast of a touched trial: continued from the world's last snapshot
    before the touch (World.before_touch), else run from the scene's start; the same either way."""
    start = world.before_touch
    truth = continued(w, scenario, start, track) if start is not None else None
    return truth if truth is not None else forecast(w, scenario)
