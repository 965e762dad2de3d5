"""The deliberative layer's common interface (Figures 3, 6 and 8).

A :class:`DeliberativeProcess` turns an observation into a :class:`Deliberation`: the predicted
ball position at the end of the current cycle, the predicted path, the collisions reasoned
through, the modelled compute time of Figure 8 and, if the path reaches the goal area, an
interception plan for the sequencing layer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.coordination.profiles import offered_budget
from delibctl.deliberation.path import Chain, predict_chain
from delibctl.world.field import contact_radius, goal_centre, goalie_box
from delibctl.world.scene import Scene

if TYPE_CHECKING:
    from delibctl.config import Config
    from delibctl.deliberation.knowledge import Knowledge
from delibctl.world.simulator import Observation

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class InterceptionPlan:
    """Go to ``target`` and be there by ``ball_time`` (absolute simulated seconds).

    ``rush``: the ball gets there first wherever the goalie meets it, so the sequencing layer
    drives at full speed without braking for the target.
    """

    target: Vec
    ball_time: float
    rush: bool = False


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
    """Where a prediction puts the ball ``t`` s after it was made. A path may also have
    ``positions(ts)``, the same points for increasing ``ts`` in one call (``Chain`` has it);
    evaluation.mean_distance uses it when present."""

    def position(self, t: float) -> Vec: ...


class DeliberativeProcess:
    """A ball predictor with a collision ``respond`` rule and Figure 8's time model.

    Subclasses set ``name`` and ``elements`` (knowledge elements examined per collision) and
    implement :meth:`respond`. Budget ``i`` allows ``links[i]`` collisions.
    """

    name: str = ""
    elements: int = 0
    # Whether the process predicts from the collision knowledge (acquired only if one does).
    needs_knowledge: bool = False

    @classmethod
    def build(cls, cfg: "Config", knowledge: "Knowledge | None") -> "DeliberativeProcess":
        """The process for ``cfg`` (the registry builds every process this way; a process
        with ``needs_knowledge`` is given the acquired knowledge)."""
        return cls(cfg.world, cfg.processes, knowledge) if cls.needs_knowledge else cls(cfg.world, cfg.processes)  # type: ignore[call-arg]

    def __init__(self, world: WorldConfig, processes: ProcessConfig) -> None:
        self.world = world
        self.cfg = processes
        self.links: tuple[int, ...] = self.links_of(processes)

    @classmethod
    def links_of(cls, processes: ProcessConfig) -> tuple[int, ...]:
        """The collisions each budget allows, shallowest first (Figure 8: 1, 2 or 3)."""
        return tuple(range(1, processes.max_chain + 1))

    @classmethod
    def budgets_of(cls, processes: ProcessConfig) -> tuple[float, ...]:
        """The budgets (ms) a process of this class offers under ``processes``, without building
        one (its knowledge is not needed to know what it costs)."""
        return tuple(cls.cost(processes, n) for n in cls.links_of(processes))

    @classmethod
    def budget_for(cls, processes: ProcessConfig, budget_ms: float, name: str | None = None) -> float:
        """The budget (ms) of this class under ``processes`` that ``budget_ms`` names: what
        ``evaluate --budget`` is checked by before anything runs, without building a process
        (its knowledge is not needed to know its budgets). ``name``: the registered name the
        message says (default: the class's)."""
        return offered_budget(name or cls.name, budget_ms, cls.budgets_of(processes))

    @classmethod
    def elements_of(cls, processes: ProcessConfig) -> int:
        """Knowledge elements examined per collision under ``processes`` (a process whose
        knowledge size is a setting says so here)."""
        return cls.elements

    @classmethod
    def cost(cls, processes: ProcessConfig, links: int, elements: int | None = None) -> float:
        """Figure 8: 10 ms overhead + 0.1 ms per element examined, once per collision in the chain."""
        n = cls.elements_of(processes) if elements is None else elements
        return round(processes.overhead_ms + processes.ms_per_element * n * links, 9)

    def time_for(self, links: int) -> float:
        return self.cost(self.cfg, links, self.elements)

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
        budgets = self.budgets_ms
        return self.links[budgets.index(offered_budget(self.name, budget_ms, budgets))]

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        raise NotImplementedError

    def charged_ms(self, budget_ms: float, chain: Chain) -> float:
        """The modelled reasoning time of a deliberation (``processes.time_model``): what
        delays its plan and what the time measures count. The chain's depth is the budget's
        under every model."""
        model = self.cfg.time_model
        if model == "budget":
            return budget_ms
        if model == "free":  # the decomposition's reference: prediction without delay
            return 0.0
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
        plan = None
        conclusive = not chain.truncated
        # A chain stopped at a collision it could not reason through makes no plan (Figure 6's
        # "no further prediction"); a conclusive one plans wherever its path crosses the
        # goalie's region, whether or not it then reaches the goal.
        if conclusive:
            samples = chain.samples_in(self.world.plan_spacing, meeting_box(self.world))
            plan = plan_interception(samples, obs, self.world, charged / 1000.0)
        return Deliberation(
            process=self.name,
            budget_ms=budget_ms,
            predicted=chain.position(self.cfg.cycle_period),
            path=chain.points(),
            collisions=chain.collisions,
            modelled_ms=charged,
            plan=plan,
            trajectory=chain,
            conclusive=conclusive,
            wall_ms=wall_ms,
        )


def meeting_box(w: WorldConfig) -> tuple[float, float, float, float]:
    """Where the ball's centre may be for the goalie, inside its box, to touch it."""
    x_lo, x_hi, y_lo, y_hi = goalie_box(w)
    c = contact_radius(w)
    return (x_lo - c, x_hi + c, y_lo - c, y_hi + c)


def reach_time_from_rest(distance: float, vmax: float, amax: float) -> float:
    """Least time to cover ``distance`` from rest and stop there (trapezoidal speed profile)."""
    if distance <= vmax * vmax / amax:
        return 2.0 * math.sqrt(distance / amax)
    return distance / vmax + vmax / amax


def reach_time(distance: float, v_along: float, v_across: float, vmax: float, amax: float) -> float:
    """Time for the goalie to reach a point ``distance`` away and stop, from its current velocity.

    ``v_along`` is its speed towards the point (negative: away), ``v_across`` the component
    across that line, which must be shed too. The along-line motion is the exact 1-D bang-bang
    profile from ``v_along``; shedding ``v_across`` runs alongside it (the larger of the two
    times): an approximation of the 2-D minimum time, exact when ``v_across`` is zero.
    """
    a = amax
    if v_along < 0.0:  # stop first, then cover the extra distance from rest
        t_along = -v_along / a + reach_time_from_rest(distance + v_along * v_along / (2 * a), vmax, a)
    else:
        v0 = min(v_along, vmax)
        stopping = v0 * v0 / (2 * a)
        if stopping >= distance:  # overshoots: stop, then come back
            t_along = v0 / a + reach_time_from_rest(stopping - distance, vmax, a)
        else:
            peak = math.sqrt((2 * a * distance + v0 * v0) / 2)
            if peak <= vmax:
                t_along = (2 * peak - v0) / a
            else:
                cruise = distance - (vmax * vmax - v0 * v0) / (2 * a) - vmax * vmax / (2 * a)
                t_along = (vmax - v0) / a + vmax / a + cruise / vmax
    return max(t_along, abs(v_across) / a)


def plan_interception(
    samples: Iterable[tuple[float, float, float]],
    obs: Observation,
    w: WorldConfig,
    delay: float,
) -> InterceptionPlan | None:
    """Where to meet the ball along its predicted path (section IV.A's interception plan).

    ``samples`` are (t, x, y) points of the predicted path, ``t`` seconds after ``obs`` (those
    outside :func:`meeting_box` are skipped: no goalie in its box can touch the ball there). The goalie stands ``world.plan_offset`` of the contact radius from the
    point towards the goal's centre (so the ball strikes its front), clamped into its box, and
    touches the ball once within the contact radius of it, so it needs to cover the distance less what the
    contact radius leaves. The target is the first point it can reach, from its current
    position and velocity, once the plan takes effect (after ``delay`` s) before the ball;
    failing that, the point it misses by the least time, to be rushed at without braking.
    None when the path never passes where the goalie may touch it.
    """
    best: tuple[float, float, float, float] | None = None  # (lateness, t, x, y)
    for lateness, t, gx, gy in meetings(samples, obs.robot_position, obs.robot_velocity, w, delay):
        if lateness <= 0.0:
            return InterceptionPlan((gx, gy), obs.t + t)
        if best is None or lateness < best[0]:
            best = (lateness, t, gx, gy)
    if best is None:
        return None
    return InterceptionPlan((best[2], best[3]), obs.t + best[1], rush=True)


def meetings(
    samples: Iterable[tuple[float, float, float]], position: Vec, velocity: Vec, w: WorldConfig, delay: float
) -> Iterator[tuple[float, float, float, float]]:
    """(lateness, t, x, y) of every point of a path where the goalie could meet the ball.

    For each sample (t, ball x, y) the goalie could touch from its box, where it would stand
    (``world.plan_offset`` of the contact radius on the goal's side of the ball, clamped into
    its box) and how late it would be there (s; <= 0: in time) starting ``delay`` s from now at
    ``position`` and ``velocity``. The planner's geometry, shared with the ``plan`` evaluation
    measure (evaluation.plan_miss).
    """
    x_lo, x_hi, y_lo, y_hi = goalie_box(w)
    rx, ry = position
    vx, vy = velocity
    vmax, amax = w.robot_max_speed, w.robot_max_acceleration
    contact = contact_radius(w)
    cx, cy = goal_centre(w)
    offset = w.plan_offset * contact
    for t, x, y in samples:
        # Stand on the goal's side of the ball's centre, so it strikes the goalie's front.
        ux, uy = cx - x, cy - y
        norm = math.hypot(ux, uy)
        if norm > 1e-9:
            gx, gy = x + ux / norm * offset, y + uy / norm * offset
        else:
            gx, gy = x, y
        gx = x_lo if gx < x_lo else (x_hi if gx > x_hi else gx)
        gy = y_lo if gy < y_lo else (y_hi if gy > y_hi else gy)
        slack = contact - math.hypot(x - gx, y - gy)
        if slack < 0.0:
            continue  # out of touch from anywhere the goalie may stand
        dx, dy = gx - rx, gy - ry
        d = math.hypot(dx, dy)
        if d > 1e-9:
            along, across = (vx * dx + vy * dy) / d, (vy * dx - vx * dy) / d
        else:
            along, across = 0.0, 0.0
        need = max(0.0, d - slack)
        yield delay + reach_time(need, along, across, vmax, amax) - t, t, gx, gy
