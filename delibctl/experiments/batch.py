"""A batch of runs recorded in the experience store: what ``train`` and ``evaluate`` do.

A batch (a study in the store) is a list of run plans with the config and the profile set they
use. Each finished trial is committed with its samples and the profile updates it caused in
one transaction, so a kill loses at most the trials still in progress, and ``--resume``
recomputes exactly those (trial seeds derive from the run seed and the trial index).
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl import testhooks
from delibctl.config import Config, from_mapping
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.provenance import Provenance
from delibctl.coordination.selectors import SelectionRule
from delibctl.deliberation.knowledge import acquire
from delibctl.experiments.executor import Executor
from delibctl.experiments.learnt import fit_plans
from delibctl.experiments.reuse import copy_run
from delibctl.experiments.runs import RunPlan, execute, prefetch
from delibctl.experiments.scored import scored_per_plan
from delibctl.trial import TrialResult

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import ScoredArms

FORMAT = "delibctl-batch/1"
# Finished trials are committed together at most this often (seconds): a hard kill loses at
# most the trials in progress and those finished in the last COMMIT_SECONDS.
COMMIT_SECONDS = 0.25
# The fault suite's hooks (saying each committed trial, holding after N) are delibctl.testhooks';
# their names stay importable from here, where the tests have always found them.
REPORT_SAVED_ENV = testhooks.REPORT_SAVED_ENV
HOLD_AFTER_ENV = testhooks.HOLD_AFTER_ENV
HOLD_SECONDS = testhooks.HOLD_SECONDS
_hold_after = testhooks.hold_after
# What a batch (and each of its runs) is: learning, held-out scoring (experiment 1's
# validation), or evaluating a selector.
BATCH_KINDS = ("train", "validate", "evaluate")


@dataclass(frozen=True, slots=True)
class Batch:
    name: str
    kind: str  # one of BATCH_KINDS
    cfg: Config
    plans: tuple[RunPlan, ...]
    profile_set: str | None
    learn: bool  # whether the batch writes to the profile set
    # Recorded by a delibctl from before issue 10's science (its config has no evaluation
    # section): its trials came from another trial loop, so it can be read but not resumed.
    legacy: bool = False
    # The study row this batch is part of (a reproduce study, a sensitivity study, ...): recorded
    # as its parent when the batch is made; None for a batch of one's own (train, evaluate).
    parent: str | None = None

    def run_name(self, i: int) -> str:
        return self.name if len(self.plans) == 1 else f"{self.name}/{i + 1:02d}-{self.plans[i].selector}"

    def to_dict(self, scored: Sequence[ScoredArms] | None = None) -> dict[str, Any]:
        """The batch as stored. ``scored``: what each plan's trials score per cycle, recorded in
        its plan (run_batch gives it, from the processes it builds; ``db check`` reads it)."""
        plans = [
            {**{f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name not in ("rule", "fitted")},
             "rule": _rule_dict(p.rule)}
            for p in self.plans
        ]
        if scored is not None:
            plans = [{**p, a.KEY: a.as_dict()} for p, a in zip(plans, scored, strict=True)]
        return {
            "format": FORMAT,
            "kind": self.kind,
            "config": self.cfg.to_dict(),
            "profile_set": self.profile_set,
            "learn": self.learn,
            "plans": plans,
        }

    @staticmethod
    def from_dict(name: str, data: dict[str, Any]) -> "Batch":
        if data.get("format") != FORMAT:
            raise ValueError(f"{name}: not a batch this delibctl can resume")
        # Only the plan's own fields: what a stored plan records beside them (the arms its
        # trials score, ScoredArms) is a fact about its runs, not part of the plan.
        fields = {f.name for f in dataclasses.fields(RunPlan)} - {"rule", "params", "fitted"}
        plans = tuple(
            RunPlan(**{k: v for k, v in p.items() if k in fields}, rule=_rule_from(p["rule"]),
                    params=tuple((str(k), str(v)) for k, v in p.get("params", ())))
            for p in data["plans"]
        )
        config = data["config"]
        legacy = "evaluation" not in config
        return Batch(name, data["kind"], stored_config(config), plans, data["profile_set"], data["learn"], legacy)


def stored_config(config: dict[str, Any]) -> Config:
    """A config as stored with a batch or group: settings added since it was stored take the
    value that reproduces what it ran, not today's default."""
    experiment = config.get("experiment", {})
    if "early_checkpoints" not in experiment:  # a batch from before early checkpoints took none
        experiment = {**experiment, "early_checkpoints": []}
    if "fixed_arms" not in experiment:  # a study from before issue 26 evaluated no extra arms
        experiment = {**experiment, "fixed_arms": False}
    perception = config.get("perception", {})
    if "features" not in perception:  # from before the features were a setting: the paper's five
        from delibctl.perception import PAPER_FEATURES

        config = {**config, "perception": {**perception, "features": list(PAPER_FEATURES)}}
    return from_mapping({**config, "experiment": experiment})


def _rule_dict(rule: SelectionRule) -> dict[str, Any]:
    data = dataclasses.asdict(rule)
    if data["deadline_ms"] == float("inf"):
        data["deadline_ms"] = None  # JSON has no infinity: "no deadline"
    return data


def _rule_from(data: dict[str, Any]) -> SelectionRule:
    deadline = data.get("deadline_ms")
    return SelectionRule(**{**data, "deadline_ms": float("inf") if deadline is None else deadline})


@dataclass
class BatchOutcome:
    run_ids: list[int]
    # run id -> the trials run now (not the resumed ones); empty lists unless keep_results
    results: dict[int, list[TrialResult]]
    physics_steps: int = 0
    elapsed_s: float = 0.0


def _start_batch(store: ExperienceStore, batch: Batch, resume: bool) -> dict[str, Any]:
    """What is checked and written before a batch's first run: no other learner of its set, its
    knowledge, its profile set's provenance, and (unless resumed) its study row. Returns the
    batch as recorded, which each of its runs' configs extends."""
    if batch.learn and batch.profile_set is not None:
        store.check_no_other_learner(batch.profile_set, batch.name)  # before anything is written
    # The predictors' knowledge is part of what a run used: keep it (deduplicated by digest),
    # and name it in the batch so a reader can load it instead of acquiring it again.
    cfg = batch.cfg
    knowledge = acquire(cfg.world, cfg.processes, cfg.knowledge)
    if batch.profile_set is not None:
        # Before anything else is written: a set learnt under another layout (or, to learn
        # into, other knowledge or alpha) is refused here (coordination.provenance).
        store.ensure_profile_set(batch.profile_set, provenance_of(cfg, knowledge.digest()), learning=batch.learn)
    digest = store.save_knowledge(knowledge)
    if resume:
        stored = store.get_study(batch.name)  # an unknown name is a clear error
        if batch.legacy or Batch.from_dict(batch.name, stored.config).legacy:
            raise ValueError(
                f"{batch.name}: recorded by a delibctl from before its science changed (issue 10); "
                "its trials cannot be continued by this version: start a new batch"
            )
    # What each run's trials score per cycle, from the processes they build (a plugin's too):
    # recorded in every stored plan, and each run says which plan it is, for `db check`.
    record = batch.to_dict(scored_per_plan(cfg, batch.plans, knowledge))
    if not resume:
        store.create_study(name=batch.name, config={**record, "knowledge_digest": digest}, seed=cfg.experiment.seed,
                           kind=batch.kind, parent=batch.parent)
    return record


def _open_run(store: ExperienceStore, batch: Batch, i: int, plan: RunPlan,
              record: dict[str, Any]) -> tuple[int, set[int] | None]:
    """Run ``i`` of the batch, created if it is not stored yet, else marked running again: its
    id and the trial indices it has done (None: it is completed, nothing to do)."""
    from delibctl.experiments.environment import run_environment
    from delibctl.store.records import PLAN_INDEX  # here: the store's package imports SQLAlchemy

    name = batch.run_name(i)
    run = store.find_run(name)
    if run is None:
        run_id = store.create_run(
            name=name, kind=batch.kind, selector=plan.selector,
            process=plan.selector if batch.kind == "train" else None,
            profile_set=batch.profile_set, learn=batch.learn, config={**record, PLAN_INDEX: i},
            seed=plan.seed, run_index=plan.stream, trials_planned=plan.trials, study=batch.name,
            provenance=run_environment(),
        )
        return run_id, set()
    if run.status == "completed":
        return run.id, None
    done = store.done_trial_indices(run.id)
    store.set_run_status(run.id, "running")
    return run.id, done


def run_batch(
    store: ExperienceStore,
    batch: Batch,
    executor: Executor,
    *,
    resume: bool = False,
    on_trial: Callable[[TrialResult], None] = lambda r: None,
    block_trials: int | None = None,
    early_checkpoints: Collection[int] = (),
    commit_seconds: float = COMMIT_SECONDS,
    keep_results: bool = False,
    reuse: Callable[[Batch, dict[str, Any]], Mapping[int, int]] | None = None,
    on_copied: Callable[[bool], None] = lambda intercepted: None,
) -> BatchOutcome:
    """Run (or finish) every run of the batch, committing finished trials as they complete.

    Trials finished within ``commit_seconds`` of the last commit are committed together
    (0: each on its own); ``on_trial`` is called for each once it is committed. An interrupt or
    error commits every finished trial first. ``keep_results``: also return the TrialResults
    (kept in memory: only for small batches). A run that learns snapshots its profiles after
    each of ``early_checkpoints`` trials and every ``block_trials`` (see :func:`is_checkpoint`).
    ``reuse(batch, record)``: plan index -> a stored run whose trials that plan's run copies
    instead of simulating them (experiments/reuse.py; ``on_copied(intercepted)`` per trial copied).
    """
    started = time.perf_counter()
    report_saved = testhooks.report_saved()  # read once per batch, as the hold below
    hold_after = testhooks.hold_after()
    if hold_after is not None:
        commit_seconds = 0.0
    committed = 0  # trials of the batch committed by this call (counted only for the hook)
    # Selectors fitted from stored samples (the learnt coordinator), before anything is written:
    # a missing extra or training set is one line and writes nothing.
    batch = dataclasses.replace(batch, plans=fit_plans(store, batch.plans, batch.profile_set, batch.cfg))
    record = _start_batch(store, batch, resume)
    sources = reuse(batch, record) if reuse is not None else {}
    profiles = ProfileTable()
    outcome = BatchOutcome([], {})
    # On a pool, the trials of every run go out as one stream, so the workers stay busy across
    # the runs' boundaries (None: run by run, e.g. a coordinator that learns as it goes).
    todos = [[] if i in sources else _todo(store, batch, i, p) for i, p in enumerate(batch.plans)]
    # A batch that only reads its profile set reads it once, as it starts, for all its runs
    # (serial or on a pool alike: a writer elsewhere cannot give its runs different sets).
    read_once = store.load_profiles(batch.profile_set) if batch.profile_set is not None and not batch.learn else None
    streams = prefetch(batch.cfg, list(zip(batch.plans, todos)), executor,
                       (lambda: read_once) if read_once is not None else None)
    try:
        for i, plan in enumerate(batch.plans):
            name = batch.run_name(i)
            run_id, done_already = _open_run(store, batch, i, plan, record)
            outcome.run_ids.append(run_id)
            if done_already is None:  # completed already
                continue
            done = done_already
            # A learning run reads the set at its start: it continues from what the last run left.
            if read_once is not None:
                profiles = read_once
            else:
                profiles = store.load_profiles(batch.profile_set) if batch.profile_set else ProfileTable()
            todo = [k for k in range(plan.trials) if k not in done]
            writes = batch.learn and batch.profile_set is not None
            block = block_trials if (writes and block_trials) else None
            # A kill between a checkpoint's commit and its snapshot: take the snapshot now (the
            # profiles loaded are the set as it stood after those trials).
            if (block and done and is_checkpoint(len(done), block, early_checkpoints)
                    and not store.has_snapshot(run_id, len(done))):
                assert batch.profile_set is not None, "block is set only when writes (to a profile set)"
                store.snapshot_profiles(batch.profile_set, f"{name}@{len(done)}", run_id, len(done), profiles)
            if i in sources:  # the same run of another study: its trials copied, not simulated
                copy_run(store, batch, i, run_id, sources[i], done, profiles,
                         functools.partial(is_checkpoint, block_trials=block, early=early_checkpoints) if block else None,
                         on_copied)
                store.set_run_status(run_id, "completed")
                outcome.results[run_id] = []
                continue
            results: list[TrialResult] = []
            # Finished trials wait at most ``commit_seconds`` to be committed, together, in one
            # transaction with the profiles as they stand after the last of them (a transaction
            # costs milliseconds of SQLAlchemy, a trial ~10 ms): see docs/performance.md.
            ready: list[tuple[int, TrialResult]] = []
            last_commit = time.perf_counter()
            consistent = profiles  # the profiles as they stood when the last trial finished

            def commit(table: ProfileTable) -> None:
                nonlocal last_commit, committed
                if ready:
                    store.save_trials(
                        run_id, ready,
                        batch.profile_set if writes else None,
                        table if writes else None,
                        batch.cfg.learning.alpha if writes else None,
                    )
                    for index, result in ready:
                        if report_saved:  # the fault suite's evidence of what was committed (tests/faultlib.py)
                            print(f"saved run={run_id} trial={index}", file=sys.stderr, flush=True)
                        on_trial(result)
                    if hold_after is not None:
                        committed += len(ready)
                    ready.clear()
                    if hold_after is not None and committed >= hold_after:
                        _hold(committed)
                last_commit = time.perf_counter()

            try:
                count = len(done)
                if streams is not None and todo != todos[i]:  # the store changed under us (another writer)
                    raise RuntimeError(f"run {name}: its stored trials changed while the batch started")
                for index, result in execute(plan, batch.cfg, profiles, todo, executor, streams[i] if streams else None):
                    ready.append((index, result))
                    if writes:  # an interrupt may land mid-learning (of the next trial): keep a copy
                        consistent = profiles.copy()
                    count += 1
                    outcome.physics_steps += result.steps + result.extra_steps
                    if keep_results:
                        results.append(result)
                    if block and is_checkpoint(count, block, early_checkpoints):
                        commit(profiles)  # a snapshot follows the trials it covers
                        assert batch.profile_set is not None, "block is set only when writes (to a profile set)"
                        store.snapshot_profiles(batch.profile_set, f"{name}@{count}", run_id, count, profiles)
                    elif time.perf_counter() - last_commit >= commit_seconds:
                        commit(profiles)
                commit(profiles)
            except KeyboardInterrupt:
                _best_effort(lambda: commit(consistent))  # an interrupt loses only trials in progress
                raise
            except BaseException:
                _best_effort(lambda: commit(consistent))
                # Best effort too: a store lost past its retry time must not hide why the run stopped.
                _best_effort(lambda: store.set_run_status(run_id, "failed"))
                raise
            store.set_run_status(run_id, "completed")
            outcome.results[run_id] = results
    except KeyboardInterrupt:
        # Said in the store at once (not left to the stale-run timeout), whatever the moment:
        # also between a run's creation and its first trial, or as it is being completed.
        _best_effort(lambda: mark_stopped(store, batch.name, "interrupted"))
        raise
    except BaseException:
        _best_effort(lambda: mark_stopped(store, batch.name, "failed"))
        raise
    store.set_study_status(batch.name, "completed")
    outcome.elapsed_s = time.perf_counter() - started
    return outcome


def provenance_of(cfg: Config, knowledge_digest: str) -> Provenance:
    """What a run of ``cfg`` learns under: its class layout, its knowledge, its alpha."""
    from delibctl.perception.layout import layout_of

    return Provenance.of(layout_of(cfg.perception, cfg.world).describe(), knowledge_digest, cfg.learning.alpha)


def is_checkpoint(trials_done: int, block_trials: int, early: Collection[int]) -> bool:
    """Whether a learning run snapshots its profiles after ``trials_done`` trials: after each
    early checkpoint (Figure 10 sees Q before it has converged), then every block."""
    return trials_done % block_trials == 0 or trials_done in early


def _hold(committed: int) -> None:
    """The test hook's stop: wait to be killed (and fail the run if nobody does)."""
    testhooks.hold(f"held after {committed} committed trials ({HOLD_AFTER_ENV})")
    raise RuntimeError(f"{HOLD_AFTER_ENV}: held {HOLD_SECONDS:g} s and was not killed")


def _todo(store: ExperienceStore, batch: Batch, i: int, plan: RunPlan) -> list[int]:
    """The trial indices run ``i`` of the batch still has to run (all of them for a new run)."""
    run = store.find_run(batch.run_name(i))
    if run is None:
        return list(range(plan.trials))
    if run.status == "completed":
        return []
    done = store.done_trial_indices(run.id)
    return [k for k in range(plan.trials) if k not in done]


def _best_effort(write: Callable[[], None]) -> None:
    """Write what an interrupt or error leaves (the finished trials, a status); a failing store
    must not hide the interrupt or error."""
    try:
        write()
    except Exception:  # the original exception is what the caller reports
        pass


def default_batch_name(command: str, what: str, seed: int, profiles: str | None) -> str:
    """A batch's default name: ``train-all-s1``; with a profile set other than ``default``, its
    name too (``train-all-big-s1``), so batches of two sets never collide (issue 28)."""
    part = "" if profiles in (None, "default") else f"-{profiles}"
    return f"{command}-{what}{part}-s{seed}"


def free_batch_name(store: ExperienceStore, name: str) -> str:
    """``name`` when the store has no row of that name, else the first free ``name-2``,
    ``name-3``, ...: what a default name becomes when it is taken."""
    if store.find_study(name) is None:
        return name
    n = 2
    while store.find_study(f"{name}-{n}") is not None:
        n += 1
    return f"{name}-{n}"


def mark_stopped(store: ExperienceStore, name: str, status: str) -> None:
    """The runs of the row ``name`` (and of its parts) still 'running' become ``status``
    ('interrupted' or 'failed': one process runs a batch), and so does the row if it is still
    said to be running (stopped between two runs, it has no running run to say so)."""
    for run in store.list_runs(study=name, status="running", parts=True):
        store.set_run_status(run.id, status)
    info = store.find_study(name)
    if info is not None and info.status == "running":
        store.set_study_status(name, status)


def trials_saved(store: ExperienceStore, batch: Batch) -> tuple[int, int]:
    """(trials the store holds, trials planned) of the batch: what an interrupt leaves to ``--resume``."""
    return sum(run.trials_done for run in store.list_runs(study=batch.name)), sum(p.trials for p in batch.plans)
