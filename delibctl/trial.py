"""One trial of the ball-interception task: the architecture of Figure 3 running in a loop.

Every cycle (200 ms): the preprocessor classifies what the goalie sees; the selector picks a
(process, budget); the process predicts and maybe plans; the plan reaches the sequencing layer
once its modelled compute time has passed; at the cycle's end the prediction is scored
against where the ball actually is. A cycle cut short by the end of the trial is scored at
that moment. Pure: values in, a :class:`TrialResult` out.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass, field, fields

import numpy as np

from delibctl import seeding
from delibctl.config import Config
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.selectors import Choice, OracleSelector, PerfectSelector, Selector
from delibctl.deliberation.base import Deliberation, DeliberativeProcess, plan_interception
from delibctl.evaluation import prediction_error
from delibctl.perception import Preprocessor
from delibctl.sequencing import PlanReport, Sequencer
from delibctl.world.forecast import Forecast, ForecastPath, forecast
from delibctl.world.layout import Scenario, draw_scenario
from delibctl.world.scene import Scene
from delibctl.world.simulator import CollisionEvent, Observation, World

Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Sample:
    """One (class, process, budget, error) experience: what the profiles learn from."""

    cycle: int
    problem_class: int
    process: str
    budget_ms: float
    error: float
    modelled_ms: float
    wall_ms: float
    exploration: bool
    acted: bool  # this arm's plan drove the goalie (training also scores shallower budgets)

    @property
    def reward(self) -> float:
        return -self.error

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        # Pickled as constructor arguments: several times cheaper than the dataclass default
        # (a worker sends every trial's samples to the parent, see docs/performance.md).
        return (Sample, _SAMPLE_FIELDS(self))


@dataclass(frozen=True, slots=True)
class CycleRecord:
    cycle: int
    t: float
    problem_class: int
    process: str
    budget_ms: float
    source: str
    predicted: Vec
    actual: Vec
    error: float
    modelled_ms: float
    wall_ms: float
    collisions: int
    planned: bool

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        return (CycleRecord, _CYCLE_FIELDS(self))


@dataclass(frozen=True, slots=True)
class TrialResult:
    seed: int
    outcome: str
    duration_s: float
    steps: int  # physics steps of the trial itself
    extra_steps: int  # physics steps of the robot-free forecast (oracle, perfect), else 0
    modelled_ms: float  # total modelled reasoning time of the arms that acted
    cycles: tuple[CycleRecord, ...]
    samples: tuple[Sample, ...]
    # The ball touched the goalie (an interception only if no goal followed within
    # world.confirm_s of the touch: ``outcome`` says which).
    touched: bool = False
    # Scene facts from the robot-free path (world/ceiling.py): whether the ball would have
    # entered the goal with no goalie, and whether any admissible goalie motion could touch
    # it before the trial ends (the reachability ceiling). None where not computed.
    goal_bound: bool | None = None
    reachable: bool | None = None
    plans: tuple[PlanReport, ...] = ()
    events: tuple[CollisionEvent, ...] = ()
    trajectory: tuple[tuple[float, ...], ...] = ()
    scenario: Scenario | None = field(default=None, compare=False)

    @property
    def intercepted(self) -> bool:
        return self.outcome == "intercepted"

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        return (TrialResult, _RESULT_FIELDS(self))


def _getter(cls: type) -> operator.attrgetter:  # type: ignore[type-arg]
    """All of a dataclass's fields, in order, as one tuple (a C-level getter)."""
    return operator.attrgetter(*(f.name for f in fields(cls)))


_SAMPLE_FIELDS = _getter(Sample)
_CYCLE_FIELDS = _getter(CycleRecord)
_RESULT_FIELDS = _getter(TrialResult)


def run_trial(
    cfg: Config,
    seed: int,
    selector: Selector,
    processes: dict[str, DeliberativeProcess],
    *,
    score_all_budgets: bool = False,
    learner: tuple[ProfileTable, float] | None = None,
    record_trajectory: bool = False,
) -> TrialResult:
    """Run the trial drawn from ``seed``.

    ``score_all_budgets``: also score every shallower budget of the acting process (training:
    the deeper chain contains them). ``learner``: (profiles, alpha) to learn from each cycle as
    it ends, so a learning coordinator acts on what it has just learnt.
    """
    w = cfg.world
    scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
    choice_rng = seeding.rng(seed, 1)
    world = World(w, scenario)
    scene = Scene(world.space, w.ball_radius)
    pre = Preprocessor(cfg.perception, w, scene)
    seq = Sequencer(w)
    truth: Forecast | None = forecast(w, scenario) if selector.needs_truth else None
    cycle_steps = int(round(cfg.processes.cycle_period / w.dt))
    tick_steps = int(round(w.control_period / w.dt))
    robot = world.robot
    assert robot is not None
    rows: list[tuple[float, ...]] = []
    advance = (lambda n: world.advance_recording(n, rows)) if record_trajectory else world.advance

    cycles: list[CycleRecord] = []
    samples: list[Sample] = []
    modelled_total = 0.0
    k = 0
    while not world.done:
        obs = world.observe()
        cls = pre.classify(obs).index
        choice, acting, scored = _deliberate(cfg, selector, processes, scene, obs, cls, truth, choice_rng, score_all_budgets)
        seq.submit(acting.plan, obs.t + acting.modelled_ms / 1000.0, acting.conclusive)
        modelled_total += acting.modelled_ms

        if record_trajectory:
            end = world.steps + cycle_steps
            while world.steps < end and not world.done:
                p = robot.position
                world.drive(seq.tick(world.t, (p.x, p.y)))
                advance(min(tick_steps, end - world.steps))
        else:
            # The same tick loop inside the world: only space.step runs between control ticks.
            world.advance_controlled(cycle_steps, tick_steps, seq.tick)

        actual, _ = world.ball_state()
        elapsed = world.t - obs.t
        for d in scored:
            predicted = d.trajectory.position(elapsed)
            error = prediction_error(predicted, actual)
            acted = d is acting
            sample = Sample(k, cls, d.process, d.budget_ms, error, d.modelled_ms, d.wall_ms, choice.exploration, acted)
            samples.append(sample)
            if learner is not None:
                learner[0].learn(cls, d.process, d.budget_ms, error, learner[1])
            if acted:
                cycles.append(
                    CycleRecord(
                        k, obs.t, cls, d.process, d.budget_ms, choice.source,
                        predicted, actual, error, d.modelled_ms, d.wall_ms,
                        d.collisions, d.plan is not None,
                    )
                )
        k += 1
    seq.finish()
    return TrialResult(
        seed=seed,
        outcome=world.outcome or "timeout",
        duration_s=world.t,
        steps=world.steps,
        extra_steps=truth.steps if truth is not None else 0,
        modelled_ms=modelled_total,
        cycles=tuple(cycles),
        samples=tuple(samples),
        plans=tuple(seq.reports),
        events=world.events,
        trajectory=tuple(rows),
        scenario=scenario,
    )


def _deliberate(
    cfg: Config,
    selector: Selector,
    processes: dict[str, DeliberativeProcess],
    scene: Scene,
    obs: Observation,
    cls: int,
    truth: Forecast | None,
    rng: np.random.Generator,
    score_all_budgets: bool,
) -> tuple[Choice, Deliberation, list[Deliberation]]:
    """(choice, the deliberation that acts, the deliberations to score)."""
    if isinstance(selector, PerfectSelector):
        assert truth is not None
        started = time.perf_counter()
        goal = truth.goal_time
        plan = plan_interception(truth.samples(obs.t), None if goal is None else goal - obs.t, obs, cfg.world, 0.0)
        path = ForecastPath(truth, obs.t)
        d = Deliberation(
            "perfect", 0.0, path.position(cfg.processes.cycle_period), (), 0, 0.0, plan, path,
            conclusive=True, wall_ms=(time.perf_counter() - started) * 1000.0,
        )
        return Choice("perfect", 0.0, "perfect"), d, [d]
    if isinstance(selector, OracleSelector):
        assert truth is not None
        # Virtual best: every arm, scored in hindsight against the true ball position.
        target = truth.at(obs.t + cfg.processes.cycle_period)
        best: Deliberation | None = None
        best_key = (math.inf, math.inf)
        for name, proc in processes.items():
            for d in proc.deliberate_all(scene, obs).values():
                key = (round(prediction_error(d.predicted, target), 9), d.modelled_ms)
                if key < best_key:
                    best, best_key = d, key
        assert best is not None
        return Choice(best.process, best.budget_ms, "oracle"), best, [best]
    choice = selector.choose(cls, rng)
    proc = processes[choice.process]
    if score_all_budgets:
        all_budgets = proc.deliberate_all(scene, obs)
        return choice, all_budgets[choice.budget_ms], list(all_budgets.values())
    d = proc.deliberate(scene, obs, choice.budget_ms)
    return choice, d, [d]
