"""The paper's measures from stored rows (pure: rows in, numbers out).

Experiment 1 (Figure 10): at every checkpoint of training (a few early, then every block), the
RMS between the snapshot Q(C, d, t) and the errors of held-out validation trials of the same
process (every budget scored, never learnt from), over those samples of arm (d, t); the floor
beside it is the RMS of the same errors about their class means, which no per-class estimate
can beat. Scoring every checkpoint on the same held-out errors means the curve moves only
because Q does.

Experiment 2 (Figures 11, 12): per selector, interception success per run and modelled
reasoning time per 100 trials, with t-based 95% intervals over the runs (scipy.stats), and
paired t-tests against the coordinator (runs share their scenes across selectors).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from delibctl.coordination.profiles import ProfileTable

Key = tuple[int, str, float]


@dataclass(frozen=True, slots=True)
class Interval:
    mean: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "low": self.low, "high": self.high}


def mean_interval(values: Sequence[float], confidence: float = 0.95) -> Interval:
    """Mean with a Student-t confidence interval (a single value: a zero-width interval)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    m = float(x.mean()) if len(x) else math.nan
    if len(x) < 2 or float(x.std(ddof=1)) == 0.0:
        return Interval(m, m, m)
    low, high = stats.t.interval(confidence, len(x) - 1, loc=m, scale=stats.sem(x))
    return Interval(m, float(low), float(high))


def paired_test(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided p-value of a paired t-test (nan when it is undefined)."""
    from scipy import stats

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) < 2 or len(x) != len(y) or np.all(x - y == 0):
        return 1.0 if len(x) == len(y) and len(x) >= 2 else math.nan
    return float(stats.ttest_rel(x, y).pvalue)


@dataclass(frozen=True, slots=True)
class TrialRow:
    run_index: int
    trial_index: int
    seed: int
    outcome: str
    modelled_ms: float


@dataclass(frozen=True, slots=True)
class SelectorSummary:
    selector: str
    runs: int
    trials: int
    success: Interval  # % of trials intercepted, over runs
    reasoning_ms: Interval  # modelled reasoning time per 100 trials, over runs
    goals: int
    intercepted: int
    physical_share: float  # failures on scenes where even the perfect goalie conceded a goal
    per_run_success: tuple[float, ...]
    per_run_ms: tuple[float, ...]

    def as_dict(self) -> dict[str, object]:
        return {
            "selector": self.selector, "runs": self.runs, "trials": self.trials,
            "success_pct": self.success.as_dict(), "reasoning_ms_per_100": self.reasoning_ms.as_dict(),
            "goals_conceded": self.goals, "intercepted": self.intercepted,
            "physical_limit_share_of_failures": self.physical_share,
        }


def summarise(rows_by_selector: Mapping[str, Iterable[TrialRow]]) -> dict[str, SelectorSummary]:
    # The paper's "physical limits": failures on scenes where even perfect foresight conceded.
    perfect_failed: set[int] = {r.seed for r in rows_by_selector.get("perfect", ()) if r.outcome == "goal"}
    have_perfect = "perfect" in rows_by_selector
    out: dict[str, SelectorSummary] = {}
    for selector, rows in rows_by_selector.items():
        by_run: dict[int, list[TrialRow]] = defaultdict(list)
        for r in rows:
            by_run[r.run_index].append(r)
        runs = sorted(by_run)
        success = [100.0 * sum(r.outcome == "intercepted" for r in by_run[k]) / len(by_run[k]) for k in runs]
        ms = [100.0 * sum(r.modelled_ms for r in by_run[k]) / len(by_run[k]) for k in runs]
        flat = [r for k in runs for r in by_run[k]]
        failures = [r for r in flat if r.outcome != "intercepted"]
        share = (sum(r.seed in perfect_failed for r in failures) / len(failures)) if (failures and have_perfect) else math.nan
        out[selector] = SelectorSummary(
            selector, len(runs), len(flat), mean_interval(success), mean_interval(ms),
            sum(r.outcome == "goal" for r in flat), sum(r.outcome == "intercepted" for r in flat),
            share, tuple(success), tuple(ms),
        )
    return out


def comparisons(summary: Mapping[str, SelectorSummary], against: str = "coordinated") -> dict[str, dict[str, float]]:
    """Paired t-tests of ``against`` vs every other selector, on success and reasoning time."""
    if against not in summary:
        return {}
    base = summary[against]
    out: dict[str, dict[str, float]] = {}
    for name, s in summary.items():
        if name == against:
            continue
        out[name] = {
            "success_diff_pct": base.success.mean - s.success.mean,
            "success_p": paired_test(base.per_run_success, s.per_run_success),
            "time_ratio": base.reasoning_ms.mean / s.reasoning_ms.mean if s.reasoning_ms.mean else math.nan,
            "time_p": paired_test(base.per_run_ms, s.per_run_ms),
        }
    return out


@dataclass(frozen=True, slots=True)
class BlockRMS:
    process: str
    budget_ms: float
    block: int  # the checkpoint's number in its run, 1-based (early checkpoints count too)
    trials_done: int  # training trials before the snapshot: Figure 10's x axis
    rms: float
    floor: float
    samples: int  # validation samples scored


def experiment1_rms(
    validation: Iterable[tuple[int, str, float, float]],
    snapshots: Mapping[tuple[str, int], ProfileTable],
) -> list[BlockRMS]:
    """Figure 10 on held-out errors.

    ``validation``: (class, process, budget, error) of trials the profiles never learnt from;
    ``snapshots``: (training run's process, trials done) -> profiles at that checkpoint. For
    each checkpoint and arm: the RMS of (Q(C_s, d, t) - e_s) over the arm's validation samples,
    with Q the class's own or, for a class the arm had not met, its pooled Q over classes (the
    coordinator's fallback). The floor, the same for every checkpoint, is the RMS of those
    errors about their class means: no per-class estimate can do better.
    """
    by_arm: dict[tuple[str, float], list[tuple[int, float]]] = defaultdict(list)
    for c, d, t, e in validation:
        by_arm[(d, t)].append((c, e))
    floors: dict[tuple[str, float], float] = {}
    for arm, rows in by_arm.items():
        by_class: dict[int, list[float]] = defaultdict(list)
        for c, e in rows:
            by_class[c].append(e)
        means = {c: float(np.mean(v)) for c, v in by_class.items()}
        floors[arm] = float(np.sqrt(np.mean([(e - means[c]) ** 2 for c, e in rows])))
    checkpoints = sorted(snapshots, key=lambda k: (k[0], k[1]))
    out: list[BlockRMS] = []
    for run_process, done in checkpoints:
        table = snapshots[(run_process, done)]
        block = 1 + sum(1 for p, k in checkpoints if p == run_process and k < done)
        for (d, t), rows in sorted(by_arm.items()):
            if d != run_process:
                continue
            sq = []
            for c, e in rows:
                own = table.get((c, d, t))
                q = own.q if own.count else table.pooled((d, t)).q
                if math.isfinite(q):
                    sq.append((q - e) ** 2)
            rms = float(np.sqrt(np.mean(sq))) if sq else math.nan
            out.append(BlockRMS(d, t, block, done, rms, floors[(d, t)], len(sq)))
    return out
