"""Running things from Python: one trial (nothing stored), a train or an evaluate batch (stored,
as the commands store them), and the registration of one's own processes, selectors, features."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.api.stored import Records, as_table
from delibctl.config import DEFAULT
from delibctl.registry import FEATURES, PROCESSES, SELECTORS

if TYPE_CHECKING:
    from delibctl.config import Config
    from delibctl.store.interface import ExperienceStore


def load_config(path: str | Path | None = None) -> Config:
    """A TOML config (every setting it leaves out at the paper's default), or the defaults."""
    from delibctl import config as cfgmod

    return cfgmod.DEFAULT if path is None else cfgmod.load(Path(path))


def open_store(url: str | Path = "delibctl.db", *, create: bool = False) -> ExperienceStore:
    """The experience store at a SQLite path or any SQLAlchemy URL (``create``: make it if missing)."""
    from delibctl.store import open_store as open_url
    from delibctl.store import resolve_url

    return open_url(resolve_url(str(url)), create=create)


def register_process(name: str, entry_point: Any, *, replace: bool = False) -> None:
    """Make a predictor known by ``name`` (a class like those in delibctl.deliberation, or
    ``"module:Class"``), for this Python session; entry points do it for every session."""
    PROCESSES.register(name, entry_point, replace=replace)


def register_selector(name: str, entry_point: Any, *, replace: bool = False) -> None:
    """Make a selector known by ``name`` (a subclass of coordination.selectors.Selector)."""
    SELECTORS.register(name, entry_point, replace=replace)


def register_feature(name: str, entry_point: Any, *, replace: bool = False) -> None:
    """Make a problem feature known by ``name`` (a subclass of perception.features.ProblemFeature),
    for ``perception.features`` to name."""
    FEATURES.register(name, entry_point, replace=replace)


def feature_names() -> tuple[str, ...]:
    return FEATURES.names()


def run_trial(seed: int, selector: str = "quantitative", *, config: Config | None = None,
              profiles: Any = None, budget_ms: float | None = None, record_trajectory: bool = False) -> Any:
    """One trial, nothing stored: the selector by name (``profiles``: a ProfileTable, or the
    records :func:`profiles` returns, for a selector that reads them; ``config``: the defaults
    unless given). Returns the TrialResult (outcome, cycles, samples, and with
    ``record_trajectory`` every physics step)."""
    from delibctl.coordination.profiles import ProcessProfile, ProfileTable
    from delibctl.coordination.selectors import SelectionRule
    from delibctl.deliberation import build_processes
    from delibctl.experiments.runs import RunPlan, make_selector, plan_processes
    from delibctl.trial import run_trial as one_trial

    config = config or DEFAULT
    table = profiles if isinstance(profiles, ProfileTable) else ProfileTable(
        {(int(p["problem_class"]), p["process"], float(p["budget_ms"])):
         ProcessProfile(float(p["q"]), int(p["count"])) for p in (profiles or [])})
    plan = RunPlan(kind="evaluate", selector=selector, seed=0, stream=0, trials=1, budget_ms=budget_ms,
                   learn=False, rule=SelectionRule("tolerance", config.learning.tolerance))
    processes = build_processes(config, names=plan_processes(plan))
    return one_trial(config, seed, make_selector(plan, config, processes, table), processes,
                     record_trajectory=record_trajectory)


@dataclass(frozen=True, slots=True)
class BatchResult:
    """What :func:`train` or :func:`evaluate` stored: the batch's ``name`` and ``kind``, its
    ``runs`` (per run: trials, intercepted, goals, modelled ms) and its result ``table``, the
    table ``delibctl evaluate`` and ``report`` print (:func:`summary`'s default table: per
    selector or process, interceptions, goals and reasoning time with their 95% intervals).

    ``result["batch"]`` and ``result["runs"]`` still work, as when this was a dict."""

    name: str
    kind: str
    runs: Records
    table: Records

    def frame(self) -> Any:
        """``table`` as a pandas DataFrame."""
        return as_table(self.table, True, list(self.table[0]) if self.table else ())

    def __getitem__(self, key: str) -> Any:
        if key == "batch":
            return self.name
        if key == "runs":
            return self.runs
        raise KeyError(key)


def run_stored(store: ExperienceStore, batch: Any, workers: int | None) -> BatchResult:
    """Run ``batch`` as the commands do; what it stored."""
    from delibctl.api.answers import summary
    from delibctl.experiments.batch import run_batch
    from delibctl.experiments.executor import make_executor

    with make_executor(workers) as executor:
        run_batch(store, batch, executor,
                  block_trials=batch.cfg.experiment.block_trials if batch.kind == "train" else None,
                  early_checkpoints=batch.cfg.experiment.early_checkpoints)
    runs = store.batch_summary(batch.name)["runs"]
    return BatchResult(batch.name, batch.kind, runs, summary(store, batch.name))


def new_name(store: ExperienceStore, name: str | None, default: str) -> str:
    """The name given (refused when taken), or the command's default name with the first free
    numbered suffix when that is taken, as the commands name batches."""
    from delibctl.experiments.batch import free_batch_name

    if name is None:
        return free_batch_name(store, default)
    if store.find_study(name) is not None:
        raise ValueError(f"a batch named {name!r} exists: pass another name")
    return name


def train(store: ExperienceStore, process: str, *, trials: int = DEFAULT.experiment.train_trials,
          profiles: str = "default", seed: int = DEFAULT.experiment.seed, name: str | None = None,
          config: Config | None = None, workers: int | None = 1) -> BatchResult:
    """``delibctl train`` for one process (built-in or registered): learn into ``profiles``."""
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan

    PROCESSES.check(process)
    cfg = (config or DEFAULT).replace("experiment", seed=seed)
    from delibctl.experiments.batch import default_batch_name

    name = new_name(store, name, default_batch_name("train", process, seed, profiles))
    plan = RunPlan(kind="train", selector=process, seed=seed, stream=TRAIN_STREAM, trials=trials)
    return run_stored(store, Batch(name, "train", cfg, (plan,), profiles, True), workers)


def evaluate(store: ExperienceStore, selector: str, *, runs: int = DEFAULT.experiment.runs,
             trials: int = DEFAULT.experiment.trials, seed: int = DEFAULT.experiment.seed,
             profiles: str | None = None, learn: bool = False, name: str | None = None,
             config: Config | None = None, workers: int | None = 1) -> BatchResult:
    """``delibctl evaluate`` for any selector (built-in or registered); ``report`` reads it."""
    from delibctl.coordination.selectors import SelectionRule
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import RunPlan, evaluate_stream
    from delibctl.registry import check_selector, selector_class

    check_selector(selector)
    if selector_class(selector).reads_profiles:
        if profiles is None:
            raise ValueError(f"selector {selector!r} reads a profile set: pass profiles=NAME")
        store.require_profile_set(profiles)
    cfg = (config or DEFAULT).replace("experiment", seed=seed)
    from delibctl.experiments.batch import default_batch_name

    name = new_name(store, name, default_batch_name("evaluate", selector, seed, profiles))
    rule = SelectionRule("tolerance", cfg.learning.tolerance)
    plans = tuple(RunPlan(kind="evaluate", selector=selector, seed=seed, stream=evaluate_stream(r),
                          trials=trials, budget_ms=None, learn=learn, rule=rule) for r in range(runs))
    return run_stored(store, Batch(name, "evaluate", cfg, plans, profiles, learn), workers)
