"""Runs of trials: what train and evaluate execute, in trial order, on any executor.

A run is a plan (who selects, which seed stream, how many trials) plus the profiles it reads.
Trial ``i`` of a run is drawn from ``seeding.trial_seed(seed, stream, i)``, so a resumed run
recomputes exactly the trials an uninterrupted one would have. Training streams are 0;
evaluation run ``r`` uses stream ``r + 1``, so evaluating never replays a training scene.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any
from dataclasses import dataclass, field

from delibctl import seeding
from delibctl.config import Config
from delibctl.coordination.profiles import Arm, ProfileTable
from delibctl.coordination.selectors import SelectionRule, Selector, SelectorContext
from delibctl.deliberation import PROCESS_NAMES, DeliberativeProcess, build_processes
from delibctl.deliberation.knowledge import Knowledge, acquire
from delibctl.experiments.executor import Executor, SerialExecutor
from delibctl.registry import PROCESSES, check_selector, selector_class
from delibctl.trial import TrialResult, run_trial

__all__ = ["RunPlan", "all_arms", "built_processes", "execute", "make_selector", "plan_processes", "prefetch"]

TRAIN_STREAM = 0
VALIDATION_STREAM = 1_000_000  # held-out training-like trials, beyond any evaluation run


def evaluate_stream(run: int) -> int:
    return run + 1


@dataclass(frozen=True, slots=True)
class RunPlan:
    kind: str  # "train" or "evaluate"
    selector: str
    seed: int
    stream: int
    trials: int
    budget_ms: float | None = None  # fixed selectors: None = the process's largest budget
    learn: bool = False  # evaluate --learn: the coordinator learns as it goes
    rule: SelectionRule = field(default_factory=SelectionRule)
    # evaluate --score-all-arms: every arm is scored every cycle (trial.run_trial)
    score_all_arms: bool = False
    params: tuple[tuple[str, str], ...] = ()  # evaluate --param KEY=VALUE (a policy's parameters)
    # What a selector that reads_samples was fitted to (experiments.learnt, when its batch
    # starts): travels with the plan to the workers; not stored (refitted from the store on resume).
    fitted: Any = field(default=None, compare=False, repr=False)

    @property
    def score_all_budgets(self) -> bool:
        # Training learns Q for every budget of its process: the deeper chain contains them.
        return self.kind == "train"

    @property
    def selector_class(self) -> type[Selector]:
        cls: type[Selector] = selector_class(self.selector)
        return cls

    @property
    def reads_profiles(self) -> bool:
        return self.selector_class.reads_profiles

    @property
    def independent_trials(self) -> bool:
        """Whether trials can run in any order (actions do not depend on what came before)."""
        cls = self.selector_class
        return not ((self.learn and cls.reads_profiles) or cls.learns_online)

    def seed_of(self, index: int) -> int:
        return seeding.trial_seed(self.seed, self.stream, index)


def all_arms(processes: dict[str, DeliberativeProcess]) -> tuple[Arm, ...]:
    return tuple((name, b) for name, p in processes.items() for b in p.budgets_ms)


def plan_processes(plan: RunPlan) -> tuple[str, ...]:
    """The processes a run uses: the paper's three, and its own if it trains or runs another."""
    return PROCESS_NAMES if plan.selector in PROCESS_NAMES or plan.selector not in PROCESSES else (
        *PROCESS_NAMES, plan.selector)


def make_selector(
    plan: RunPlan, cfg: Config, processes: dict[str, DeliberativeProcess], profiles: ProfileTable
) -> Selector:
    """The plan's selector, built by its registered class from what it may use."""
    check_selector(plan.selector)
    context = SelectorContext(plan.selector, all_arms(processes), plan.rule, cfg.learning, profiles, plan.learn,
                              plan.budget_ms, plan.params, plan.fitted)
    return plan.selector_class.build(context)


@dataclass(frozen=True, slots=True)
class _Job:
    cfg: Config
    plan: RunPlan
    profiles: dict  # type: ignore[type-arg]  # ProfileTable entries (picklable)
    # The predictors' knowledge, acquired once by the parent: a worker builds its processes
    # from it instead of re-observing collisions for a second or two at its first trial.
    knowledge: Knowledge | None = None


# The predictors each process (the parent, a worker) has built, by config and names: building
# them costs the collision knowledge (a second or two to observe, unless the parent sent it),
# so a process builds them once per config. A few configs at most: a study has one, tune a few.
_BUILT: dict[tuple[Config, tuple[str, ...]], dict[str, DeliberativeProcess]] = {}
KEEP_BUILT = 4


def built_processes(cfg: Config, names: tuple[str, ...] = PROCESS_NAMES,
                    knowledge: Knowledge | None = None) -> dict[str, DeliberativeProcess]:
    """The processes ``names`` for ``cfg``, built at this process's first asking and kept: from
    ``knowledge`` when it is given (what the parent acquired and sent with a job), else
    acquiring it. Knowledge depends only on the config, so either way they are the same."""
    key = (cfg, names)
    processes = _BUILT.get(key)
    if processes is None:
        if len(_BUILT) >= KEEP_BUILT:
            _BUILT.clear()
        processes = _BUILT[key] = build_processes(cfg, knowledge, names)
    return processes


def _job_processes(job: _Job) -> dict[str, DeliberativeProcess]:
    return built_processes(job.cfg, plan_processes(job.plan), job.knowledge)


def _run_one(job: _Job, index: int) -> TrialResult:
    processes = _job_processes(job)
    selector = make_selector(job.plan, job.cfg, processes, ProfileTable(job.profiles))
    return run_trial(job.cfg, job.plan.seed_of(index), selector, processes, score_all_budgets=job.plan.score_all_budgets,
                     score_all_arms=job.plan.score_all_arms)


@dataclass(frozen=True, slots=True)
class _BatchJob:
    cfg: Config
    plans: tuple[RunPlan, ...]
    knowledge: Knowledge | None
    profiles: dict = field(default_factory=dict)  # type: ignore[type-arg]  # read by the plans that read profiles


def _run_in_batch(job: _BatchJob, item: tuple[int, int]) -> TrialResult:
    k, index = item
    plan = job.plans[k]
    return _run_one(_Job(job.cfg, plan, job.profiles if plan.reads_profiles else {}, job.knowledge), index)


def prefetch(
    cfg: Config, plans: Sequence[tuple[RunPlan, Sequence[int]]], executor: Executor,
    profiles: Callable[[], ProfileTable] | None = None,
) -> list[Iterator[TrialResult]] | None:
    """Every plan's trials as one ordered stream on the pool: per plan, an iterator of its results.

    Runs of a batch then follow each other without the pool draining between them (the
    parent's bookkeeping between runs and each run's last trial otherwise leave workers idle).
    Only for a pool, and only when every trial is independent of the others: a coordinator
    that learns as it goes acts on what its last trial taught it, so such a batch returns None
    and runs plan by plan. A coordinator that only reads profiles gets the set ``profiles``
    reads once, for every run of the batch (which does not change it). A selector that learns
    online from its own feedback (and writes no profiles) runs each run's trials in order, so
    each run is one task, the runs side by side, with the set read the same way. Consume the
    iterators in order, each to its end.
    """
    if executor.workers <= 1:
        return None
    if all(p.selector_class.learns_online and not p.learn and p.kind == "evaluate" for p, _ in plans):
        knowledge = acquire(cfg.world, cfg.processes, cfg.knowledge)
        entries = (profiles() if profiles is not None else ProfileTable()).entries()
        pending = [executor.submit(_run_sequence, _Job(cfg, plan, entries, knowledge), list(todo)) for plan, todo in plans]
        return [_results_of(p) for p in pending]
    if any(not p.independent_trials for p, _ in plans):
        return None
    entries = {}
    if any(p.reads_profiles for p, _ in plans):
        if profiles is None:
            return None
        entries = profiles().entries()
    job = _BatchJob(cfg, tuple(p for p, _ in plans), acquire(cfg.world, cfg.processes, cfg.knowledge), entries)
    items = [(k, i) for k, (_, todo) in enumerate(plans) for i in todo]
    stream = executor.map_ordered(_run_in_batch, job, items)
    return [itertools.islice(stream, len(todo)) for _, todo in plans]


def _run_sequence(job: _Job, indices: list[int]) -> list[TrialResult]:
    """One run of a selector that learns online, its trials in order (in a worker)."""
    processes = _job_processes(job)
    selector = make_selector(job.plan, job.cfg, processes, ProfileTable(job.profiles))
    return [run_trial(job.cfg, job.plan.seed_of(i), selector, processes, score_all_arms=job.plan.score_all_arms)
            for i in indices]


def _results_of(pending: Any) -> Iterator[TrialResult]:
    yield from pending.result()


def execute(
    plan: RunPlan,
    cfg: Config,
    profiles: ProfileTable,
    indices: Iterable[int],
    executor: Executor | None = None,
    results: Iterator[TrialResult] | None = None,
) -> Iterator[tuple[int, TrialResult]]:
    """Run the plan's trials ``indices`` in order, yielding each result as it is ready.

    ``profiles`` is what the selector reads. When the run learns, it is updated in place, in
    trial and cycle order, exactly as if the trials had run one after another. ``results``:
    the trials' results already under way (from :func:`prefetch`), in ``indices`` order.
    """
    indices = list(indices)
    alpha = cfg.learning.alpha
    if not plan.independent_trials and results is None:
        # A learning coordinator acts on what it has just learnt, a selector that learns online
        # on what it was told: strictly sequential, one selector for the whole run.
        processes = built_processes(cfg, plan_processes(plan))
        selector = make_selector(plan, cfg, processes, profiles)
        for i in indices:
            result = run_trial(cfg, plan.seed_of(i), selector, processes, score_all_arms=plan.score_all_arms,
                               learner=(profiles, alpha) if plan.learn or plan.kind == "train" else None)
            yield i, result
        return
    pool = executor or SerialExecutor()
    if results is None:
        knowledge = acquire(cfg.world, cfg.processes, cfg.knowledge) if pool.workers > 1 else None
        # Only a coordinator reads profiles: other jobs travel without them.
        job = _Job(cfg, plan, profiles.entries() if plan.reads_profiles else {}, knowledge)
        results = pool.map_ordered(_run_one, job, indices)
    for i, result in zip(indices, results):
        if plan.kind == "train" or plan.learn:
            profiles.learn_all(
                ((s.problem_class, s.process, s.budget_ms, s.error) for s in result.samples), alpha
            )
        yield i, result
