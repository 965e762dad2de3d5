"""What the store holds, as records (a list of dicts) or pandas DataFrames: studies, runs with
their settings, trials, samples, profiles. Read through the store's own methods."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, fields
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

Records = list[dict[str, Any]]
SettingsColumns = Literal["differ", "all", "none"]


def as_table(records: Records, as_frame: bool, columns: Sequence[str]) -> Any:
    """``records`` as they are, or as a DataFrame of ``columns`` (pandas is an optional extra)."""
    if not as_frame:
        return records
    try:
        import pandas as pd
    except ImportError:
        needs = "as_frame=True needs pandas: pip install 'delibctl[pandas]' (or pass as_frame=False)"
        raise ImportError(needs) from None
    return pd.DataFrame.from_records(records, columns=list(columns))


def studies(store: ExperienceStore, *, as_frame: bool = False) -> Any:
    """What `delibctl studies list` shows: studies, groups, train and evaluate batches."""
    from delibctl.experiments.subjects import listing

    records = [asdict(s) for s in listing(store)]
    return as_table(records, as_frame, ("name", "kind", "order", "created", "status"))


def frozen(value: Any) -> Any:
    """Lists (and lists in lists) as tuples: a column's values can then be compared and grouped."""
    return tuple(frozen(v) for v in value) if isinstance(value, (list, tuple)) else value


def flat(mapping: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Nested settings as dotted keys (``config.learning.alpha``), lists as tuples."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = frozen(value)
    return out


def run_settings(config_json: str, configs: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """A run's settings: its batch's config (``config.*``, every setting, those added since it
    was stored at the value that reproduces it) and its own plan (``plan.*``). ``configs``: the
    flattened configs seen so far, by their JSON (a batch's runs share one; reading it is the
    slow part)."""
    from delibctl.experiments.batch import stored_config

    doc = json.loads(config_json)
    plans = doc.get("plans") or [{}]
    plan = dict(plans[min(int(doc.get("plan_index", 0)), len(plans) - 1)])
    for known in ("kind", "selector", "seed", "trials", "learn"):  # already a run's own columns
        plan.pop(known, None)
    configs = {} if configs is None else configs
    key = json.dumps(doc["config"], sort_keys=True)
    if key not in configs:
        configs[key] = flat(stored_config(doc["config"]).to_dict(), "config.")
    return {**configs[key], **flat(plan, "plan.")}


def runs(store: ExperienceStore, batch: str | None = None, *, settings: SettingsColumns = "differ",
         as_frame: bool = False) -> Any:
    """Every run (of ``batch`` and, for a study, of its batches), oldest first, with its
    settings as columns (``config.learning.alpha``, ``plan.rule.tolerance``, ...): by default
    only those that differ between the runs listed, ``settings="all"`` for every one,
    ``"none"`` for none."""
    if settings not in ("differ", "all", "none"):
        raise ValueError(f"settings={settings!r}: choose 'differ', 'all' or 'none'")
    from delibctl.store.records import RunInfo

    found = store.list_runs(study=batch, parts=True)
    if batch is not None and not found:
        store.get_study(batch)  # the store's one error for a name it does not have
    records = [{k: v for k, v in asdict(r).items() if k != "config_json"} for r in found]
    keys: list[str] = []
    if settings != "none":
        configs: dict[str, dict[str, Any]] = {}
        per_run = [run_settings(r.config_json, configs) for r in found]
        keys = list(dict.fromkeys(k for s in per_run for k in s))
        if settings == "differ":
            keys = [k for k in keys if len({repr(s.get(k)) for s in per_run}) > 1]
        for row, s in zip(records, per_run, strict=True):
            row.update({k: s.get(k) for k in keys})
    columns = [f.name for f in fields(RunInfo) if f.name != "config_json"]
    return as_table(records, as_frame, [*columns, *keys])


def run_ids(store: ExperienceStore, batch: str) -> dict[int, Any]:
    """The runs of ``batch`` (and its parts) by id; the store's error for a name it lacks."""
    found = {r.id: r for r in store.list_runs(study=batch, parts=True)}
    if not found:
        store.get_study(batch)
    return found


TRIAL_COLUMNS = ("run", "selector", "trial_index", "seed", "outcome", "duration_s", "steps", "extra_steps",
                 "modelled_ms", "cycles", "touched", "goal_bound", "reachable")


def trials(store: ExperienceStore, batch: str, *, as_frame: bool = False) -> Any:
    """One record per trial of a batch (or of every batch of a study)."""
    by_id = run_ids(store, batch)
    records = []
    for t in store.trials_for_runs(by_id):
        row = asdict(t)
        run = by_id[row.pop("run_id")]
        records.append({"run": run.name, "selector": run.selector, **row})
    return as_table(records, as_frame, TRIAL_COLUMNS)


SAMPLE_COLUMNS = ("run", "trial_index", "cycle", "problem_class", "process", "budget_ms", "error", "acted")


def samples(store: ExperienceStore, batch: str, *, acted_only: bool = False, as_frame: bool = False) -> Any:
    """Every scored prediction (class, process, budget, error) of a batch's trials; ``acted``
    marks the one the goalie acted on each cycle (training scores every budget)."""
    by_id = run_ids(store, batch)
    array = store.samples_for_runs(by_id, acted_only=acted_only)
    records = [{"run": by_id[int(r["run_id"])].name, "trial_index": int(r["trial_index"]),
                "cycle": int(r["cycle"]),
                "problem_class": int(r["problem_class"]), "process": str(r["process"]),
                "budget_ms": float(r["budget_ms"]), "error": float(r["error"]), "acted": bool(r["acted"])}
               for r in array]
    return as_table(records, as_frame, SAMPLE_COLUMNS)


PROFILE_COLUMNS = ("problem_class", "label", "process", "budget_ms", "q", "count")


def profiles(store: ExperienceStore, name: str, *, as_frame: bool = False) -> Any:
    """A profile set: Q (expected error, m) and sample count per (class, process, budget)."""
    from delibctl.perception.layout import recorded_layout

    store.require_profile_set(name)
    layout = recorded_layout(store.profile_provenance(name).layout)  # the layout it was learnt under
    records = [{"problem_class": c, "label": layout.label(c) if c < layout.count else "?", "process": d,
                "budget_ms": t, "q": p.q, "count": p.count}
               for (c, d, t), p in store.load_profiles(name)]
    return as_table(records, as_frame, PROFILE_COLUMNS)
