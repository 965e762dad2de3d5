"""One trial of the ball-interception task: the architecture of Figure 3 running in a loop.

Every cycle (200 ms): the preprocessor classifies what the goalie sees; the selector picks a
(process, budget); the process predicts and maybe plans; the plan reaches the sequencing layer
once its modelled compute time has passed; once the evaluation's window has passed (the
cycle's end, or ``evaluation.horizon_s`` later) the prediction is scored against where the
ball actually was. A window cut short by the end of the trial (or the goalie's touch) is
scored on what happened of it. A touch is an interception only if no goal follows within
``world.confirm_s``. Pure: values in, a :class:`TrialResult` out.
"""

from __future__ import annotations

import math
import operator
import time
from bisect import bisect_left
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from delibctl import evaluation, seeding
from delibctl.config import Config
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.selectors import Choice, Feedback, Selector
from delibctl.deliberation.base import Deliberation, DeliberativeProcess, plan_interception
from delibctl.perception import Preprocessor
from delibctl.sequencing import Intent, PlanReport, Sequencer
from delibctl.world import ceiling
from delibctl.world.field import Scenario, draw_scenario
from delibctl.world.forecast import Forecast, ForecastPath, after_touch, forecast, touch_watch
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
    # The probability the selector chose this arm (acting samples); None for an arm scored
    # without acting (a shallower budget in training, every other arm with score_all_arms).
    propensity: float | None = None
    # The percept's raw measurements behind the class (Preprocessor.measure, the layout's
    # order; issue 29): one tuple shared by every sample of a cycle. None: not measured.
    features: tuple[float, ...] | None = None

    @property
    def reward(self) -> float:
        return -self.error

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        # Pickled as constructor arguments: several times cheaper than the dataclass default
        # (a worker sends every trial's samples to the parent, see docs/performance.md).
        return (Sample, _SAMPLE_FIELDS(self))


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """One cycle of the acting arm. ``predicted`` and ``actual`` are the ball at the cycle's end
    (or the trial's, if sooner); ``error`` is the evaluation measure's (over its whole window)."""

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
    # The robot-free forecast's length in physics steps (oracle, perfect, touched trials), else 0: a touched
    # trial's forecast runs only the steps after its snapshot (world/forecast.py after_touch), the same path.
    extra_steps: int
    modelled_ms: float  # total modelled reasoning time of the arms that acted
    cycles: tuple[CycleRecord, ...]
    samples: tuple[Sample, ...]
    # The ball touched the goalie (an interception only if no goal followed within
    # world.confirm_s of the touch: ``outcome`` says which).
    touched: bool = False
    # Scene facts from the robot-free path (world/ceiling.py): whether the ball would have
    # entered the goal with no goalie, and whether the reachability ceiling leaves it in reach
    # (False proves no admissible goalie motion could touch it before the trial ends; True
    # proves nothing). None where not computed.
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
    score_all_arms: bool = False,
    learner: tuple[ProfileTable, float] | None = None,
    record_trajectory: bool = False,
    scenario: Scenario | None = None,
) -> TrialResult:
    """Run the trial drawn from ``seed`` (or, given ``scenario``, that scene; its seed still
    drives the trial's other draws).

    ``score_all_budgets``: also score every shallower budget of the acting process (training:
    the deeper chain contains them). ``score_all_arms``: score every arm of every process each
    cycle, the acting one as usual (full information: ASlib export, off-policy evaluation's
    direct method); only the acting arm drives the goalie or is told to the selector. ``learner``: (profiles, alpha) to learn from each
    prediction as soon as its score is known, so a learning coordinator acts on what it has
    learnt so far (with the "horizon" measure that is ``horizon_s`` after the prediction).
    """
    w = cfg.world
    # Training may learn every arm from every cycle (learning.from_all_arms), not only its budgets.
    score_all_arms = score_all_arms or (score_all_budgets and cfg.learning.from_all_arms)
    if scenario is None:
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
    choice_rng = seeding.rng(seed, 1)
    world = World(w, scenario)
    world.watch = 0.0 if selector.needs_truth else touch_watch(w, scenario)  # (forecast.after_touch)
    scene = Scene(world.space, w.ball_radius)
    pre = Preprocessor(cfg.perception, w, scene)
    seq = Sequencer(w)
    truth: Forecast | None = forecast(w, scenario) if selector.needs_truth else None
    period = cfg.processes.cycle_period
    wait = evaluation.window(cfg.evaluation, period)
    cycle_steps = int(round(period / w.dt))
    tick_steps = int(round(w.control_period / w.dt))
    tick = w.control_period
    robot = world.robot
    assert robot is not None
    rows: list[tuple[float, ...]] = []
    track: list[Vec] = []  # the ball's position at every control tick: track[i] at i * tick

    def run(n: int) -> int:
        """Up to ``n`` steps under the sequencing layer, recording the ball at every tick."""
        if not record_trajectory:
            # The tick loop inside the world: only space.step runs between control ticks.
            return world.advance_controlled(n, tick_steps, seq.tick, track)
        start = world.steps
        while world.steps < start + n and not world.done:  # the same loop, every step recorded
            world.mark(track)
            p, b, v = robot.position, world.ball.position, robot.velocity
            world.drive(seq.tick(world.t, (p.x, p.y), (b.x, b.y), (v.x, v.y)))
            world.advance_recording(min(tick_steps, start + n - world.steps), rows)
        return world.steps - start

    def actual(t: float) -> Vec:
        i = int(round(t / tick))
        if t >= world.t - 1e-9 or i >= len(track):  # now (the trial's end, or this tick's yet to come)
            return world.ball_state()[0]
        return track[i]

    cycles: list[CycleRecord] = []
    samples: list[Sample] = []
    # Predictions whose score is not known yet, in cycle order (the evaluation's window).
    pending: list[_Pending] = []

    plan_measure = cfg.evaluation.measure == "plan"

    def ball_path(t0: float, available: float) -> np.ndarray:
        """Rows (s after ``t0``, x, y) of the actual ball from ``t0`` over ``available`` s, at
        every control tick: the trial's own path, or the robot-free one where it has it (the
        goalie's touch ends the trial's)."""
        if truth is not None:
            return evaluation.path_rows(truth.window(t0, available), tick)
        # actual(i * tick) for every tick of the window, without a call per tick: the track up
        # to the first tick for which actual() gives the ball's position now (the track's end,
        # or a tick still to come; i * tick grows with i, so one search finds it), and that
        # position from there on.
        i0 = int(round(t0 / tick))
        i1 = i0 + int(available / tick + 1e-9) + 1
        limit = min(i1, len(track))
        # (an empty range, i0 >= limit, gives cut = i0: the whole window is the ball now)
        cut = i0 + bisect_left(range(i0, limit), world.t - 1e-9, key=lambda i: i * tick)
        points = track[i0:cut]
        if cut < i1:
            points += [world.ball_state()[0]] * (i1 - cut)
        return evaluation.path_rows(points, tick)

    def score(item: _Pending, available: float) -> None:
        k, obs, cls, choice, acting, scored, held, intents, feats = item
        if plan_measure:
            path = ball_path(obs.t, available)
            robot = (obs.robot_position, obs.robot_velocity)
            assert held is not None
            errors = evaluation.plan_misses(held, [(i.target, i.start) for i in intents], robot, path, w)
        else:
            at = evaluation.offsets(cfg.evaluation, period, available)
            truth_at = [actual(obs.t + dt) for dt in at]  # once, for every prediction scored on this cycle
            errors = [evaluation.mean_distance(d.trajectory, at, truth_at) for d in scored]
        for d, error in zip(scored, errors):
            acted = d is acting
            samples.append(Sample(k, cls, d.process, d.budget_ms, error, d.modelled_ms, d.wall_ms, choice.exploration, acted,
                                  choice.propensity if acted else None, feats))
            if learner is not None:
                learner[0].learn(cls, d.process, d.budget_ms, error, learner[1])
            if acted:
                selector.observe(Feedback(k, obs.t, cls, d.process, d.budget_ms, error, d.modelled_ms, choice.exploration))
                end = min(period, available)
                cycles.append(
                    CycleRecord(
                        k, obs.t, cls, d.process, d.budget_ms, choice.source,
                        d.trajectory.position(end), actual(obs.t + end), error, d.modelled_ms, d.wall_ms,
                        d.collisions, d.plan is not None,
                    )
                )

    modelled_total = 0.0
    k = 0
    while not world.done:
        obs = world.observe()
        measured, feats = pre.measure(obs)
        cls = measured.index
        choice, acting, scored = selector.deliberate(
            Cycle(cfg, processes, scene, obs, cls, truth, choice_rng, score_all_budgets, score_all_arms, seq, feats))
        # What each scored arm would have made the goalie do, fixed now (before the acting arm
        # changes the plan in force): what the plan measure scores.
        intents = [seq.intent(d, obs.t, obs.ball_position) for d in scored] if plan_measure else []
        held = seq.held(obs.ball_position) if plan_measure else None
        seq.submit(acting.plan, obs.t + acting.modelled_ms / 1000.0, acting.conclusive)
        modelled_total += acting.modelled_ms
        pending.append(_Pending(k, obs, cls, choice, acting, scored, held, intents, feats))

        run(cycle_steps)
        if not world.done:
            now = world.t
            while pending and pending[0].obs.t + wait <= now + 1e-9:
                score(pending.pop(0), wait)
        k += 1
    # The trial ended (or the goalie touched the ball, after which its path is the goalie's
    # doing): what is still waiting is scored on the part of its window that happened. The
    # plan measure asks where the ball would have gone had no goalie touched it: the robot-free
    # path after a touch.
    end_t = world.t
    touched = world.outcome == "intercepted"
    if plan_measure and touched and truth is None and pending:
        truth = after_touch(w, scenario, world, track)
    for item in pending:
        horizon = truth.end_time if (plan_measure and truth is not None) else end_t
        score(item, min(wait, horizon - item.obs.t))
    path_end = world.ball_state()[0]
    if touched:  # an interception only if no goal follows within confirm_s of the touch
        seq.hold((robot.position.x, robot.position.y))
        world.confirm(int(round(w.confirm_s / w.dt)), run)
        seq.plan = None  # the hold is no plan of the deliberative layer's: not reported
    seq.finish()
    # Scene facts, from the robot-free path: the forecast after a touch (or where the selector
    # has it anyway); without a touch the trial's own path, which then is the robot-free one.
    # A touched trial's ceiling is computed too, not assumed: db check holds the bound to it.
    # The path's contacts (where it may bend) and end time keep the ceiling tight.
    if touched or truth is not None:
        truth = truth if truth is not None else after_touch(w, scenario, world, track)
        goal_bound = truth.outcome == "goal"
        reachable = ceiling.reachable(truth.positions, truth.tick, w, truth.contacts, truth.end_time)
    else:
        goal_bound = world.outcome == "goal"
        reachable = ceiling.reachable([*track, path_end], tick, w, world.contacts, world.t)
    return TrialResult(
        seed=seed,
        outcome=world.outcome or "timeout",
        duration_s=world.t,
        steps=world.steps,
        extra_steps=truth.steps if truth is not None else 0,
        modelled_ms=modelled_total,
        cycles=tuple(cycles),
        samples=tuple(samples),
        touched=touched,
        goal_bound=goal_bound,
        reachable=reachable,
        plans=tuple(seq.reports),
        events=world.events,
        trajectory=tuple(rows),
        scenario=scenario,
    )


class _Pending(NamedTuple):
    """A cycle's deliberations waiting for their score (the evaluation's window)."""

    cycle: int
    obs: Observation
    problem_class: int
    choice: Choice
    acting: Deliberation
    scored: list[Deliberation]
    held: Vec | None  # the plan measure's: where the goalie was heading when they were made
    intents: list[Intent]  # the plan measure's: what each scored arm would make the goalie do
    features: tuple[float, ...]  # the percept's raw measurements (Preprocessor.measure)


@dataclass(slots=True)
class Cycle:
    """One cycle as a selector's ``deliberate`` sees it: the class, its random stream, and the
    means to run a choice, or (for a selector that ``needs_truth``) to use the true path."""

    cfg: Config
    processes: dict[str, DeliberativeProcess]
    scene: Scene
    obs: Observation
    problem_class: int
    truth: Forecast | None
    rng: np.random.Generator
    score_all_budgets: bool
    score_all_arms: bool = False
    sequencer: Sequencer | None = None  # the plan measure's fallbacks (the plan in force)
    features: tuple[float, ...] = ()  # the percept's raw measurements (a learnt coordinator's input)

    def run(self, choice: Choice) -> tuple[Choice, Deliberation, list[Deliberation]]:
        """The chosen process deliberates for the chosen budget (and, in training, every budget
        its deeper chain contains is scored too; with ``score_all_arms`` every arm is)."""
        proc = self.processes[choice.process]
        if self.score_all_arms:
            every = [d for p in self.processes.values() for d in p.deliberate_all(self.scene, self.obs).values()]
            acting = next(d for d in every if d.process == choice.process and d.budget_ms == choice.budget_ms)
            return choice, acting, every
        if self.score_all_budgets:
            all_budgets = proc.deliberate_all(self.scene, self.obs)
            return choice, all_budgets[choice.budget_ms], list(all_budgets.values())
        d = proc.deliberate(self.scene, self.obs, choice.budget_ms)
        return choice, d, [d]

    def perfect(self) -> tuple[Choice, Deliberation, list[Deliberation]]:
        """Prediction from the true future path at no cost."""
        truth, obs = self.truth, self.obs
        assert truth is not None, "a selector that uses the truth must say needs_truth"
        started = time.perf_counter()
        plan = plan_interception(truth.samples(obs.t), obs, self.cfg.world, 0.0)
        path = ForecastPath(truth, obs.t)
        d = Deliberation(
            "perfect", 0.0, path.position(self.cfg.processes.cycle_period), (), 0, 0.0, plan, path,
            conclusive=True, wall_ms=(time.perf_counter() - started) * 1000.0,
        )
        return Choice("perfect", 0.0, "perfect"), d, [d]

    def hindsight_best(self) -> tuple[Choice, Deliberation, list[Deliberation]]:
        """The virtual best on the evaluation measure: every arm scored in hindsight against
        the true path, on the same instants its own score will use; ties to the cheaper arm."""
        truth, obs, cfg = self.truth, self.obs, self.cfg
        assert truth is not None, "a selector that uses the truth must say needs_truth"
        available = truth.end_time - obs.t
        if cfg.evaluation.measure == "plan":
            assert self.sequencer is not None, "the plan measure needs the sequencing layer's state"
            seq = self.sequencer
            path = evaluation.path_rows(truth.window(obs.t, min(cfg.evaluation.horizon_s, available)), truth.tick)
            robot = (obs.robot_position, obs.robot_velocity)
            held = seq.held(obs.ball_position)

            def measures(ds: list[Deliberation]) -> list[float]:
                intents = [(i.target, i.start) for i in (seq.intent(d, obs.t, obs.ball_position) for d in ds)]
                return evaluation.plan_misses(held, intents, robot, path, cfg.world)
        else:
            at = evaluation.offsets(cfg.evaluation, cfg.processes.cycle_period, available)
            future = lambda dt: truth.at(obs.t + dt)  # noqa: E731

            def measures(ds: list[Deliberation]) -> list[float]:
                return [evaluation.score(d.trajectory, at, future) for d in ds]
        best: Deliberation | None = None
        best_key = (math.inf, math.inf)
        every = [d for proc in self.processes.values() for d in proc.deliberate_all(self.scene, obs).values()]
        for d, measure in zip(every, measures(every)):
            key = (round(measure, 9), d.modelled_ms)
            if key < best_key:
                best, best_key = d, key
        assert best is not None
        # With score_all_arms every arm is scored as usual beside the one that acts.
        return Choice(best.process, best.budget_ms, "oracle"), best, every if self.score_all_arms else [best]
