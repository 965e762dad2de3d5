"""Choosing the measured constants on tuning seeds, never on the seeds claims are tested on.

For each setting of the grid, one at a time with every other at the config's value, and each
tuning seed (``tuning.seeds``): experiment 1 trains the three processes (``train_trials``
each, the seed's training stream) and the coordinator is evaluated on ``runs`` x ``trials``
of the seed's evaluation streams. The choice rule: the value with the highest mean
interceptions over the tuning seeds (an exact tie to the config's value, then to the cheaper);
:func:`standard_error` says how far apart two values must be to tell them apart on this much
data, and the table prints it (docs/decisions.md keeps the earlier rule and why it changed). Nothing is written to the store: a tuning is a measurement, printed with its table
(docs/decisions.md keeps the table the defaults were chosen from). Pure: values in, rows out.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from delibctl.config import Config
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.selectors import SelectionRule
from delibctl.deliberation import PROCESS_NAMES
from delibctl.experiments.executor import Executor
from delibctl.experiments.runs import TRAIN_STREAM, RunPlan, evaluate_stream, execute
from delibctl.perception import PAPER_FEATURES


# The constants chosen by measuring, and the values tried (docs/decisions.md, "tuning"). A key
# "a+b" sets two settings together (its values are pairs): the tolerance is in the measure's
# units, so each measure is tried with tolerances of its own scale.
DEFAULT_GRID: dict[str, tuple[Any, ...]] = {
    "evaluation.measure+learning.tolerance": (
        ("cycle", 0.1), ("horizon", 0.05), ("horizon", 0.1), ("horizon", 0.2),
        ("plan", 0.0), ("plan", 0.01), ("plan", 0.02), ("plan", 0.05),
    ),
    "evaluation.horizon_s": (1.0, 2.0, 3.0),
    "perception.lookahead": (0.5, 1.0, 1.5),
    "learning.alpha": (0.05, 0.1, 0.3),
    "learning.min_count": (1, 5),
    "perception.speed_edges": ((1.0, 3.0), (2.0, 5.0), (3.0, 6.5)),
    "perception.features": (PAPER_FEATURES, (*PAPER_FEATURES, "arrival")),
    "processes.max_chain": (3, 4, 5),
    "world.plan_offset": (0.5, 0.75, 1.0),
}


@dataclass(frozen=True, slots=True)
class TuneRow:
    key: str  # "section.setting"
    value: Any
    seed: int
    interceptions_pct: float
    reasoning_ms_per_100: float
    trials: int


def with_setting(cfg: Config, key: str, value: Any) -> Config:
    """``cfg`` with ``key`` ("section.setting", or "a+b" for two at once, ``value`` a pair) set."""
    keys = key.split("+")
    values = value if len(keys) > 1 else (value,)
    if len(values) != len(keys):
        raise ValueError(f"{key}: needs {len(keys)} values, got {value!r}")
    for k, v in zip(keys, values):
        section, _, name = k.partition(".")
        cfg = cfg.replace(section, **{name: v})
    return cfg


def current_value(cfg: Config, key: str) -> Any:
    """The config's value of ``key`` (a pair for "a+b")."""
    values = tuple(getattr(getattr(cfg, k.split(".")[0]), k.split(".")[1]) for k in key.split("+"))
    return values if len(values) > 1 else values[0]


def _training_key(cfg: Config) -> Config:
    """What the trained profiles depend on: everything but how the coordinator selects from
    them (the rule's tolerance, how many samples it trusts)."""
    return cfg.replace("learning", tolerance=0.0, min_count=1)


def tune(
    cfg: Config,
    grid: Mapping[str, Sequence[Any]],
    seeds: Sequence[int],
    executor: Executor,
    *,
    train_trials: int,
    runs: int,
    trials: int,
    on_trial: Callable[[bool], None] = lambda intercepted: None,
) -> list[TuneRow]:
    """One row per (setting, value, tuning seed); ``on_trial(intercepted)`` after every trial."""
    trained: dict[tuple[Config, int], ProfileTable] = {}
    rows: list[TuneRow] = []
    for key, values in grid.items():
        for value in values:
            c = with_setting(cfg, key, value)
            for seed in seeds:
                tk = (_training_key(c), seed)
                if tk not in trained:
                    profiles = ProfileTable()
                    for process in PROCESS_NAMES:
                        plan = RunPlan(kind="train", selector=process, seed=seed, stream=TRAIN_STREAM,
                                       trials=train_trials)
                        for _, result in execute(plan, c, profiles, range(train_trials), executor):
                            on_trial(result.intercepted)
                    trained[tk] = profiles
                rule = SelectionRule("tolerance", c.learning.tolerance)
                hits = total = 0
                ms = 0.0
                for r in range(runs):
                    plan = RunPlan(kind="evaluate", selector="coordinated", seed=seed, stream=evaluate_stream(r),
                                   trials=trials, budget_ms=None, learn=False, rule=rule)
                    for _, result in execute(plan, c, trained[tk], range(trials), executor):
                        hits += result.intercepted
                        ms += result.modelled_ms
                        total += 1
                        on_trial(result.intercepted)
                rows.append(TuneRow(key, value, seed, 100.0 * hits / total, 100.0 * ms / total, total))
    return rows


def trials_needed(cfg: Config, grid: Mapping[str, Sequence[Any]], seeds: Sequence[int], *,
                  train_trials: int, runs: int, trials: int) -> int:
    """How many trials :func:`tune` runs (trainings shared between values are counted once)."""
    values = [with_setting(cfg, key, v) for key, vs in grid.items() for v in vs]
    trainings = len({_training_key(c) for c in values})
    return len(seeds) * (trainings * len(PROCESS_NAMES) * train_trials + len(values) * runs * trials)


def choose(rows: Sequence[TuneRow], current: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The chosen value of every setting in ``rows``: the highest mean interceptions over the
    tuning seeds; an exact tie goes to the config's value (``current``), then to the cheaper.

    (Until tuning pass 6 the rule took the cheapest of the values within one standard error of
    the best; pass 6's joint check showed that, applied to every setting at once, those cheaper
    ties compound into a loss bigger than any one of them: docs/decisions.md, "tuning".)
    """
    by_key: dict[str, dict[Any, list[TuneRow]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_key[r.key][r.value].append(r)
    chosen: dict[str, Any] = {}
    for key, by_value in by_key.items():
        means = {
            v: (sum(r.interceptions_pct for r in rs) / len(rs), sum(r.reasoning_ms_per_100 for r in rs) / len(rs))
            for v, rs in by_value.items()
        }
        here = (current or {}).get(key)
        chosen[key] = max(means, key=lambda v: (round(means[v][0], 9), v == here, -means[v][1]))
    return chosen


def standard_error(rows: Sequence[TuneRow]) -> float:
    """Binomial standard error (percentage points) of the interception share over ``rows``' trials."""
    n = sum(r.trials for r in rows)
    p = sum(r.interceptions_pct * r.trials for r in rows) / (100.0 * n)
    return 100.0 * (p * (1.0 - p) / n) ** 0.5


def summary(rows: Sequence[TuneRow]) -> list[dict[str, Any]]:
    """Per (setting, value): the mean over tuning seeds and each seed's interceptions."""
    out: dict[tuple[str, Any], dict[str, Any]] = {}
    for r in rows:
        entry = out.setdefault((r.key, r.value), {"key": r.key, "value": r.value, "per_seed": {}, "ms": []})
        entry["per_seed"][r.seed] = r.interceptions_pct
        entry["ms"].append(r.reasoning_ms_per_100)
    result = []
    for entry in out.values():
        pcts = list(entry["per_seed"].values())
        result.append({
            "key": entry["key"], "value": entry["value"], "per_seed": entry["per_seed"],
            "interceptions_pct": sum(pcts) / len(pcts),
            "reasoning_ms_per_100": sum(entry["ms"]) / len(entry["ms"]),
        })
    return result
