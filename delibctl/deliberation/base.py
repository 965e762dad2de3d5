"""The deliberative layer's common interface (Figures 3, 6 and 8).

A :class:`DeliberativeProcess` turns an observation into a :class:`Deliberation`: the predicted
ball position at the end of the current cycle, the predicted path, the collisions reasoned
through, the modelled compute time of Figure 8 and, if the path reaches the goal area, an
interception plan for the sequencing layer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.deliberation.path import Chain, predict_chain
from delibctl.world.scene import Scene
from delibctl.world.simulator import Observation

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class InterceptionPlan:
    """Go to ``target`` and be there by ``ball_time`` (absolute simulated seconds)."""

    target: Vec
    ball_time: float


@dataclass(frozen=True, slots=True)
class Deliberation:
    process: str
    budget_ms: float
    predicted: Vec  # ball centre at the end of the cycle
    path: tuple[Vec, ...]
    collisions: int
    modelled_ms: float
    plan: InterceptionPlan | None
    trajectory: PredictedPath  # to score the prediction at any time (a cut-short last cycle)
    # False when the path ran into a collision the process could not reason through before
    # reaching the goal or stopping: it cannot tell, so the goalie keeps its current plan.
    conclusive: bool = True
    wall_ms: float = 0.0  # real compute time of this call


class PredictedPath(Protocol):
    def position(self, t: float) -> Vec: ...


class DeliberativeProcess:
    """A ball predictor with a collision ``respond`` rule and Figure 8's time model.

    Subclasses set ``name`` and ``elements`` (knowledge elements examined per collision) and
    implement :meth:`respond`. Budget ``i`` allows ``links[i]`` collisions.
    """

    name: str = ""
    elements: int = 0

    def __init__(self, world: WorldConfig, processes: ProcessConfig) -> None:
        self.world = world
        self.cfg = processes
        self.links: tuple[int, ...] = tuple(range(1, processes.max_chain + 1))

    # Figure 8: 10 ms overhead + 0.1 ms per element examined, once per collision in the chain.
    def time_for(self, links: int) -> float:
        return round(self.cfg.overhead_ms + self.cfg.ms_per_element * self.elements * links, 9)

    @property
    def budgets_ms(self) -> tuple[float, ...]:
        return tuple(self.time_for(n) for n in self.links)

    def links_for(self, budget_ms: float) -> int:
        cache = self.__dict__.setdefault("_links_cache", {})
        n = cache.get(budget_ms)
        if n is None:
            n = cache[budget_ms] = self._links_for(budget_ms)
        return n

    def _links_for(self, budget_ms: float) -> int:
        for n, b in zip(self.links, self.budgets_ms):
            if abs(b - budget_ms) < 1e-6:
                return n
        raise ValueError(
            f"{self.name} has no {budget_ms:g} ms budget "
            f"(its budgets: {', '.join(f'{b:g}' for b in self.budgets_ms)} ms)"
        )

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        raise NotImplementedError

    def charged_ms(self, budget_ms: float, chain: Chain) -> float:
        if self.cfg.time_model == "budget":
            return budget_ms
        return self.time_for(max(1, min(chain.collisions, self.links_for(budget_ms))) if self.elements else 0)

    def chain(self, scene: Scene, obs: Observation, links: int) -> Chain:
        w = self.world
        return predict_chain(
            scene, obs.ball_position, obs.ball_velocity, links, self.respond,
            w.rolling_deceleration, self.cfg.horizon, w.stop_speed,
        )

    def deliberate(self, scene: Scene, obs: Observation, budget_ms: float) -> Deliberation:
        return self.deliberate_all(scene, obs, (budget_ms,))[budget_ms]

    def deliberate_all(
        self, scene: Scene, obs: Observation, budgets: tuple[float, ...] | None = None
    ) -> dict[float, Deliberation]:
        """Deliberations for several budgets from one chain: deeper chains contain shallower ones."""
        started = time.perf_counter()
        budgets = self.budgets_ms if budgets is None else budgets
        links = {b: self.links_for(b) for b in budgets}
        full = self.chain(scene, obs, max(links.values()))
        wall_ms = (time.perf_counter() - started) * 1000.0 / len(budgets)
        out: dict[float, Deliberation] = {}
        for b, n in links.items():
            chain = full.prefix(n)
            out[b] = self._conclude(chain, obs, b, wall_ms)
        return out

    def _conclude(self, chain: Chain, obs: Observation, budget_ms: float, wall_ms: float) -> Deliberation:
        charged = self.charged_ms(budget_ms, chain)
        goal_time = chain.goal_time
        plan = None
        if goal_time is not None:  # no goal, no plan: the path is not even sampled
            samples = chain.samples_in(self.world.plan_spacing, defence_box(self.world))
            plan = plan_interception(samples, goal_time, obs, self.world, charged / 1000.0)
        return Deliberation(
            process=self.name,
            budget_ms=budget_ms,
            predicted=chain.position(self.cfg.cycle_period),
            path=chain.points(),
            collisions=chain.collisions,
            modelled_ms=charged,
            plan=plan,
            trajectory=chain,
            conclusive=not chain.truncated,
            wall_ms=wall_ms,
        )


def reach_time(distance: float, vmax: float, amax: float) -> float:
    """Least time for the goalie to cover ``distance`` from rest (trapezoidal speed profile)."""
    if distance <= vmax * vmax / amax:
        return 2.0 * math.sqrt(distance / amax)
    return distance / vmax + vmax / amax


def defence_box(w: WorldConfig) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi): where the goalie's centre may meet the ball (the defence band)."""
    r = w.robot_radius
    return (r, w.field_width - r, w.goal_depth + r, w.goal_depth + w.defence_band)


def plan_interception(
    samples: Iterable[tuple[float, float, float]],
    goal_time: float | None,
    obs: Observation,
    w: WorldConfig,
    delay: float,
) -> InterceptionPlan | None:
    """Where to meet a ball whose predicted path reaches the goal area (section IV.A).

    ``samples`` are (t, x, y) points of the predicted path, ``t`` seconds after ``obs``;
    ``goal_time`` is when it enters the goal area (None: it does not, so no plan). The target
    is the first point inside the defence band in front of the goal that the goalie can reach
    before the ball once the plan takes effect (after ``delay`` s); failing that, the last
    point of the path just outside the goal area.
    """
    if goal_time is None:
        return None
    x_lo, x_hi, y_lo, y_hi = defence_box(w)
    rx, ry = obs.robot_position
    vmax, amax = w.robot_max_speed, w.robot_max_acceleration
    last: tuple[float, float, float] | None = None
    for t, x, y in samples:
        if not (y_lo <= y <= y_hi and x_lo <= x <= x_hi):
            continue
        last = (t, x, y)
        if delay + reach_time(math.hypot(x - rx, y - ry), vmax, amax) <= t:
            return InterceptionPlan((x, y), obs.t + t)
    if last is None:
        return None  # the path never passes where the goalie may stand
    return InterceptionPlan((last[1], last[2]), obs.t + last[0])
