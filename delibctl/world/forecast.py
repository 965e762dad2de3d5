"""The ball's true future, from one robot-free run of the same scene.

Until the ball first touches the goalie (which ends the trial) its path does not depend on the
goalie, so a single forward simulation without it is both the perfect goalie's knowledge and
the ground truth the oracle scores every arm against: far cheaper than copying the space each
cycle.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from delibctl.config import WorldConfig
from delibctl.world.field import Scenario
from delibctl.world.simulator import World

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
    sim = World(cfg, scenario, with_robot=False)
    tick_steps = int(round(cfg.control_period / cfg.dt))
    positions: list[Vec] = [scenario.ball_position]
    sim.advance_tracking(tick_steps, positions)
    return Forecast(cfg.control_period, tuple(positions), sim.outcome or "timeout", sim.t, sim.steps,
                    sim.event_count, sim.contacts)
