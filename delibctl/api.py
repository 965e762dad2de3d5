"""The Python API: what the command line does, from a notebook or a script.

Open a store, list what it holds, read trials, samples and profiles as records or pandas
DataFrames (pandas is an optional extra: ``pip install 'delibctl[pandas]'``), and run a trial or
a batch with the built-in processes and selectors or with one's own (registered with
:func:`register_process` / :func:`register_selector`, or by entry points: docs/api.md).
Every function here reads or writes through the store's own methods: the schema is not part
of the API.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.config import DEFAULT, Config
from delibctl.registry import FEATURES, PROCESSES, SELECTORS, process_names, selector_names

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

__all__ = [
    "DEFAULT", "Config", "load_config", "open_store", "studies", "runs", "trials", "samples", "profiles",
    "run_trial", "train", "evaluate", "register_process", "register_selector", "register_feature", "process_names",
    "selector_names", "feature_names", "StoreError",
]


def __getattr__(name: str) -> Any:
    # StoreError lives with the store's SQL code: imported when asked for, so that importing
    # the API loads no database code (a notebook that only plans runs never pays for it).
    if name == "StoreError":
        from delibctl.store.errors import StoreError

        return StoreError
    raise AttributeError(f"module 'delibctl.api' has no attribute {name!r}")


def load_config(path: str | Path | None = None) -> Config:
    """A TOML config (every setting it leaves out at the paper's default), or the defaults."""
    from delibctl import config as cfgmod

    return cfgmod.DEFAULT if path is None else cfgmod.load(Path(path))


def open_store(url: str | Path = "delibctl.db", *, create: bool = False) -> ExperienceStore:
    """The experience store at a SQLite path or any SQLAlchemy URL (``create``: make it if missing)."""
    from delibctl.store import open_store as open_url, resolve_url

    return open_url(resolve_url(str(url)), create=create)


def _frame(records: list[dict[str, Any]], as_frame: bool, columns: Sequence[str]) -> Any:
    if not as_frame:
        return records
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("as_frame=True needs pandas: pip install 'delibctl[pandas]' (or pass as_frame=False)") from None
    return pd.DataFrame.from_records(records, columns=list(columns))


def studies(store: ExperienceStore, *, as_frame: bool = False) -> Any:
    """What `delibctl studies list` shows: studies, groups, train and evaluate batches."""
    from delibctl.experiments.subjects import listing

    records = [asdict(s) for s in listing(store)]
    return _frame(records, as_frame, ("name", "kind", "order", "created", "status"))


def runs(store: ExperienceStore, batch: str | None = None, *, as_frame: bool = False) -> Any:
    """Every run (of ``batch`` and, for a study, of its batches), oldest first."""
    records = []
    for r in store.list_runs(study=batch, parts=True):
        row = asdict(r)
        row.pop("config_json", None)
        records.append(row)
    columns = list(records[0]) if records else ["id", "name", "study", "kind", "selector", "status"]
    return _frame(records, as_frame, columns)


def _run_ids(store: ExperienceStore, batch: str) -> dict[int, Any]:
    found = {r.id: r for r in store.list_runs(study=batch, parts=True)}
    if not found:
        store.get_study(batch)  # the store's one error for a name it does not have
    return found


TRIAL_COLUMNS = ("run", "selector", "trial_index", "seed", "outcome", "duration_s", "steps", "extra_steps",
                 "modelled_ms", "cycles", "touched", "goal_bound", "reachable")


def trials(store: ExperienceStore, batch: str, *, as_frame: bool = False) -> Any:
    """One record per trial of a batch (or of every batch of a study)."""
    by_id = _run_ids(store, batch)
    records = []
    for t in store.trials_for_runs(by_id):
        row = asdict(t) if hasattr(t, "__dataclass_fields__") else dict(t._asdict())
        run = by_id[row.pop("run_id")]
        records.append({"run": run.name, "selector": run.selector, **row})
    return _frame(records, as_frame, TRIAL_COLUMNS)


SAMPLE_COLUMNS = ("run", "trial_index", "cycle", "problem_class", "process", "budget_ms", "error", "acted")


def samples(store: ExperienceStore, batch: str, *, acted_only: bool = False, as_frame: bool = False) -> Any:
    """Every scored prediction (class, process, budget, error) of a batch's trials; ``acted``
    marks the one the goalie acted on each cycle (training scores every budget)."""
    by_id = _run_ids(store, batch)
    array = store.samples_for_runs(by_id, acted_only=acted_only)
    records = [{"run": by_id[int(r["run_id"])].name, "trial_index": int(r["trial_index"]), "cycle": int(r["cycle"]),
                "problem_class": int(r["problem_class"]), "process": str(r["process"]),
                "budget_ms": float(r["budget_ms"]), "error": float(r["error"]), "acted": bool(r["acted"])}
               for r in array]
    return _frame(records, as_frame, SAMPLE_COLUMNS)


PROFILE_COLUMNS = ("problem_class", "label", "process", "budget_ms", "q", "count")


def profiles(store: ExperienceStore, name: str, *, as_frame: bool = False) -> Any:
    """A profile set: Q (expected error, m) and sample count per (class, process, budget)."""
    from delibctl.perception.layout import recorded_layout

    store.require_profile_set(name)
    layout = recorded_layout(store.profile_provenance(name).layout)  # the layout it was learnt under
    records = [{"problem_class": c, "label": layout.label(c) if c < layout.count else "?", "process": d, "budget_ms": t, "q": p.q, "count": p.count}
               for (c, d, t), p in store.load_profiles(name)]
    return _frame(records, as_frame, PROFILE_COLUMNS)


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


def run_trial(seed: int, selector: str = "quantitative", *, config: Config = DEFAULT, profiles: Any = None,
              budget_ms: float | None = None, record_trajectory: bool = False) -> Any:
    """One trial, nothing stored: the selector by name (``profiles``: a ProfileTable, or the
    records :func:`profiles` returns, for a selector that reads them). Returns the TrialResult
    (outcome, cycles, samples, and with ``record_trajectory`` every physics step)."""
    from delibctl.coordination.profiles import ProcessProfile, ProfileTable
    from delibctl.coordination.selectors import SelectionRule
    from delibctl.deliberation import build_processes
    from delibctl.experiments.runs import RunPlan, make_selector, plan_processes
    from delibctl.trial import run_trial as _run_trial

    table = profiles if isinstance(profiles, ProfileTable) else ProfileTable(
        {(int(p["problem_class"]), p["process"], float(p["budget_ms"])): ProcessProfile(float(p["q"]), int(p["count"]))
         for p in (profiles or [])})
    plan = RunPlan(kind="evaluate", selector=selector, seed=0, stream=0, trials=1, budget_ms=budget_ms,
                   learn=False, rule=SelectionRule("tolerance", config.learning.tolerance))
    processes = build_processes(config, names=plan_processes(plan))
    return _run_trial(config, seed, make_selector(plan, config, processes, table), processes,
                      record_trajectory=record_trajectory)


def _run(store: ExperienceStore, batch: Any, workers: int | None) -> dict[str, Any]:
    from delibctl.experiments.batch import run_batch
    from delibctl.experiments.executor import make_executor

    with make_executor(workers) as executor:
        run_batch(store, batch, executor,
                  block_trials=batch.cfg.experiment.block_trials if batch.kind == "train" else None,
                  early_checkpoints=batch.cfg.experiment.early_checkpoints)
    summary: dict[str, Any] = store.batch_summary(batch.name)
    return summary


def train(store: ExperienceStore, process: str, *, trials: int = DEFAULT.experiment.train_trials,
          profiles: str = "default", seed: int = DEFAULT.experiment.seed,
          name: str | None = None, config: Config = DEFAULT, workers: int | None = 1) -> dict[str, Any]:
    """``delibctl train`` for one process (built-in or registered): learn into ``profiles``."""
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan

    PROCESSES.check(process)
    cfg = config.replace("experiment", seed=seed)
    name = name or f"train-{process}-s{seed}"
    if store.find_study(name) is not None:
        raise ValueError(f"a batch named {name!r} exists: pass another name")
    plan = RunPlan(kind="train", selector=process, seed=seed, stream=TRAIN_STREAM, trials=trials)
    return _run(store, Batch(name, "train", cfg, (plan,), profiles, True), workers)


def evaluate(store: ExperienceStore, selector: str, *, runs: int = DEFAULT.experiment.runs,
             trials: int = DEFAULT.experiment.trials, seed: int = DEFAULT.experiment.seed,
             profiles: str | None = None, learn: bool = False, name: str | None = None,
             config: Config = DEFAULT, workers: int | None = 1) -> dict[str, Any]:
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
    cfg = config.replace("experiment", seed=seed)
    name = name or f"evaluate-{selector}-s{seed}"
    if store.find_study(name) is not None:
        raise ValueError(f"a batch named {name!r} exists: pass another name")
    rule = SelectionRule("tolerance", cfg.learning.tolerance)
    plans = tuple(RunPlan(kind="evaluate", selector=selector, seed=seed, stream=evaluate_stream(r), trials=trials,
                          budget_ms=None, learn=learn, rule=rule) for r in range(runs))
    return _run(store, Batch(name, "evaluate", cfg, plans, profiles, learn), workers)
