"""The paper's measures from stored rows (pure: rows in, numbers out).

Experiment 1 (Figure 10): at every checkpoint of training (a few early, then every block), the
RMS between the snapshot Q(C, d, t) and the errors of held-out validation trials of the same
process (every budget scored, never learnt from), over those samples of arm (d, t); the floor
beside it is the RMS of the same errors about their class means, which no per-class estimate
can beat. Scoring every checkpoint on the same held-out errors means the curve moves only
because Q does.

Experiment 2 (Figures 11, 12): per selector and run, interceptions (the paper's measure),
interceptions of the goal-bound trials, goals conceded and modelled reasoning time per 100
trials, each with a t-based 95% interval over the runs (scipy.special) clipped to what can happen;
the share of failures the reachability ceiling proves were out of reach; and the ceiling itself
(% of trials it does not prove out of reach: an upper bound on what any goalie could touch).
Runs share their scenes across
selectors, so comparisons are paired by run (and replicate). A measure that needs a fact the
store did not record (trials from before revision 0004) is None: "not recorded", never guessed.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from delibctl.coordination.profiles import ProfileTable

Key = tuple[int, str, float]
RunKey = tuple[int, int]  # (replicate, run index): the unit experiment 2 pairs and averages over
PerRun = Mapping[RunKey, float]

PERCENT = (0.0, 100.0)  # what a percentage can be
NON_NEGATIVE = (0.0, math.inf)  # what a time or a count can be
SIGNIFICANCE = 0.05  # the level of every test behind a claim


@dataclass(frozen=True, slots=True)
class Interval:
    mean: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "low": self.low, "high": self.high}


def mean_interval(
    values: Sequence[float], confidence: float = 0.95, bounds: tuple[float, float] = (-math.inf, math.inf)
) -> Interval:
    """Mean with a Student-t confidence interval, its ends clipped to ``bounds``.

    A single value (or values all equal) gives a zero-width interval. Clipping: with few runs
    the t interval of a share near 0% or 100% reaches past what can happen (with 2 runs, t is
    12.7); an end beyond ``bounds`` is moved to the bound, so an interval never claims an
    impossible value. The mean is never clipped (it lies within ``bounds`` if the values do).
    """
    from scipy.special import stdtrit

    x = np.asarray(values, dtype=float)
    m = float(x.mean()) if len(x) else math.nan
    sd = float(x.std(ddof=1)) if len(x) >= 2 else 0.0
    if sd == 0.0:
        return Interval(m, m, m)
    # scipy.stats.t.interval(confidence, n - 1, loc=m, scale=stats.sem(x)), the same operations
    # in the same order (so the same bits), without its argument checks: a report computes a
    # few hundred of these, and those checks were most of their time.
    sem = sd / len(x) ** 0.5
    low = float(stdtrit(len(x) - 1, (1.0 - confidence) / 2)) * sem + m
    high = float(stdtrit(len(x) - 1, (1.0 + confidence) / 2)) * sem + m
    lo, hi = bounds
    return Interval(m, float(min(max(low, lo), hi)), float(max(min(high, hi), lo)))


def paired_test(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided p-value of a paired t-test (nan when it is undefined)."""
    from delibctl.experiments.significance import one_sample_t_test

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) < 2 or len(x) != len(y) or np.all(x - y == 0):
        return 1.0 if len(x) == len(y) and len(x) >= 2 else math.nan
    return one_sample_t_test(x - y)


def one_sided_paired_test(
    a: Sequence[float], b: Sequence[float], alternative: str, *, ratio: float = 1.0, margin: float = 0.0
) -> float:
    """p-value of the one-sided paired t-test that mean(a - ratio*b - margin) is ``alternative``
    ('greater' or 'less') than 0; nan with fewer than 2 pairs.

    ``ratio`` and ``margin`` put the claim's threshold into the test: "c at most half of q" is
    a - 0.5*b < 0; "perfect within 5 points of the ceiling", a "not worse" claim, is refuted
    when perfect - ceiling + 5 < 0 is significant (``margin=-5``, alternative 'less'). Differences all equal (no spread: the
    t statistic is undefined) are taken at face value: p = 0 if they lie strictly on the
    alternative's side, else 1.
    """
    from delibctl.experiments.significance import one_sample_t_test

    if alternative not in ("greater", "less"):
        raise ValueError(f"alternative must be 'greater' or 'less', got {alternative!r}")
    x = np.asarray(a, dtype=float)
    y = ratio * np.asarray(b, dtype=float) + margin
    if len(x) != len(y):
        raise ValueError(f"paired test of {len(x)} against {len(y)} values")
    if len(x) < 2:
        return math.nan
    d = x - y
    if float(np.ptp(d)) == 0.0:
        side = d[0] > 0 if alternative == "greater" else d[0] < 0
        return 0.0 if side else 1.0
    return one_sample_t_test(x - y, alternative)


def paired(a: PerRun, b: PerRun) -> tuple[list[float], list[float]]:
    """The values of ``a`` and ``b`` on the runs both have (and neither left undefined), in run order."""
    keys = sorted(k for k in set(a) & set(b) if math.isfinite(a[k]) and math.isfinite(b[k]))
    return [a[k] for k in keys], [b[k] for k in keys]


class TrialRow(NamedTuple):
    """One experiment-2 trial as a summary reads it. A named tuple, not a frozen dataclass as
    the other value types: a report builds ~26,000 at the paper's size, and a frozen dataclass's
    ``__init__`` (one ``object.__setattr__`` per field) took three times as long."""

    run_index: int
    trial_index: int
    seed: int
    outcome: str
    modelled_ms: float
    # None: the store did not record it (a trial from before revision 0004).
    touched: bool | None = None
    goal_bound: bool | None = None
    reachable: bool | None = None
    replicate: int = 0  # which replicate study of a group the trial belongs to

    @property
    def intercepted(self) -> bool:
        return self.outcome == "intercepted"

    @property
    def run_key(self) -> RunKey:
        return (self.replicate, self.run_index)


@dataclass(frozen=True, slots=True)
class SelectorSummary:
    selector: str
    runs: int
    trials: int
    interceptions: Interval  # % of trials intercepted, over runs (the paper's measure)
    # % of goal-bound trials intercepted, over the runs that had any; None: not recorded
    goal_bound_interceptions: Interval | None
    goal_bound_trials: int | None
    goals: int
    goals_per_100: Interval
    reasoning_ms: Interval  # modelled reasoning time per 100 trials, over runs
    intercepted: int
    failures: int  # trials not intercepted
    # Of the failures, the share the reachability ceiling proves no goalie could have reached
    # (pooled over runs); None: not recorded, or no failures (``failures`` tells which).
    out_of_reach_share: float | None
    per_run_interceptions: PerRun
    per_run_ms: PerRun

    def as_dict(self) -> dict[str, object]:
        gb = self.goal_bound_interceptions
        return {
            "selector": self.selector, "runs": self.runs, "trials": self.trials,
            "interceptions_pct": self.interceptions.as_dict(),
            "goal_bound_interceptions_pct": None if gb is None else gb.as_dict(),
            "goal_bound_trials": self.goal_bound_trials,
            "goals_conceded": self.goals, "goals_per_100": self.goals_per_100.as_dict(),
            "reasoning_ms_per_100": self.reasoning_ms.as_dict(),
            "intercepted": self.intercepted, "failures": self.failures,
            "out_of_reach_share_of_failures": self.out_of_reach_share,
        }


@dataclass(frozen=True, slots=True)
class Ceiling:
    """The reachability ceiling: % of trials not proven out of reach (world/ceiling.py), an upper
    bound on the trials any admissible goalie motion could touch."""

    source: str  # the selector whose rows it was read from (a scene property: any would do)
    runs: int
    reachable: Interval
    per_run: PerRun

    def as_dict(self) -> dict[str, object]:
        return {"source": self.source, "runs": self.runs, "reachable_pct": self.reachable.as_dict()}


@dataclass(frozen=True, slots=True)
class VirtualBest:
    """The algorithm-selection field's yardsticks over the always-(process, budget) arms (ASlib;
    issue 26), on interceptions, over the same scenes as every selector.

    ``sbs`` is the single best arm: the one with the highest mean interceptions over these runs,
    chosen in hindsight on them (so a test against it is, if anything, biased in its favour).
    The virtual best (``vbs``) intercepts a trial if any arm did: the best arm per trial, in
    hindsight, a bound no selector of these arms reaches on every scene.
    """

    arms: tuple[str, ...]
    sbs: str
    sbs_pct: Interval
    vbs_pct: Interval
    per_run_sbs: PerRun
    per_run_vbs: PerRun

    def gap_closed(self, mean_pct: float) -> float:
        """The share of the SBS -> VBS gap a selector intercepting ``mean_pct`` closes."""
        gap = self.vbs_pct.mean - self.sbs_pct.mean
        return (mean_pct - self.sbs_pct.mean) / gap if gap > 0 else math.nan

    def as_dict(self) -> dict[str, object]:
        return {"arms": list(self.arms), "sbs": self.sbs, "sbs_pct": self.sbs_pct.as_dict(),
                "vbs_pct": self.vbs_pct.as_dict(), "runs": len(self.per_run_vbs)}


def virtual_best(rows_by_selector: Mapping[str, Iterable[TrialRow]], arms: Sequence[str],
                 summary: Mapping[str, SelectorSummary] | None = None) -> VirtualBest | None:
    """SBS and VBS over the ``arms`` (selector labels) that have rows; None with fewer than two.

    A run's VBS is taken over the trials every arm played in it (an unfinished arm's missing
    trials are left out, not counted as misses). ``summary``: :func:`summarise` of the same
    rows, when the caller has it (a selector's summary is of its own rows alone)."""
    present = [a for a in arms if a in rows_by_selector]
    rows = {a: list(rows_by_selector[a]) for a in present}
    present = [a for a in present if rows[a]]
    if len(present) < 2:
        return None
    hits = {a: {(r.run_key, r.trial_index): r.intercepted for r in rows[a]} for a in present}
    common = set.intersection(*(set(h) for h in hits.values()))
    by_run: dict[RunKey, list[bool]] = defaultdict(list)
    for key in sorted(common):
        by_run[key[0]].append(any(hits[a][key] for a in present))
    per_run_vbs = {k: 100.0 * sum(v) / len(v) for k, v in sorted(by_run.items())}
    if summary is None or not all(a in summary for a in present):
        summary = summarise({a: rows[a] for a in present})
    sbs = max(present, key=lambda a: (summary[a].interceptions.mean, -present.index(a)))
    return VirtualBest(tuple(present), sbs, summary[sbs].interceptions,
                       mean_interval(list(per_run_vbs.values()), bounds=PERCENT),
                       summary[sbs].per_run_interceptions, per_run_vbs)


def _by_run(rows: Iterable[TrialRow]) -> dict[RunKey, list[TrialRow]]:
    out: dict[RunKey, list[TrialRow]] = defaultdict(list)
    for r in rows:
        out[r.run_key].append(r)
    return dict(sorted(out.items()))


def _per_run(by_run: Mapping[RunKey, list[TrialRow]], value: Callable[[list[TrialRow]], float]) -> dict[RunKey, float]:
    return {k: value(v) for k, v in by_run.items()}


def _pct(rows: Sequence[TrialRow], hit: Callable[[TrialRow], bool]) -> float:
    return 100.0 * sum(map(hit, rows)) / len(rows) if rows else math.nan


def _finite(values: Iterable[float]) -> list[float]:
    return [v for v in values if math.isfinite(v)]


def summarise(rows_by_selector: Mapping[str, Iterable[TrialRow]]) -> dict[str, SelectorSummary]:
    """Every selector's experiment-2 measures, with intervals over its runs (and replicates)."""
    out: dict[str, SelectorSummary] = {}
    for selector, rows in rows_by_selector.items():
        by_run = _by_run(rows)
        flat = [r for v in by_run.values() for r in v]
        interceptions = _per_run(by_run, lambda v: _pct(v, lambda r: r.intercepted))
        ms = _per_run(by_run, lambda v: 100.0 * sum(r.modelled_ms for r in v) / len(v))
        goals = _per_run(by_run, lambda v: _pct(v, lambda r: r.outcome == "goal"))
        gb_interval: Interval | None = None
        gb_trials: int | None = None
        if all(r.goal_bound is not None for r in flat):
            gb_trials = sum(bool(r.goal_bound) for r in flat)
            # A run without goal-bound trials has no such rate: it is left out, not counted as 0.
            gb = _finite(_pct([r for r in v if r.goal_bound], lambda r: r.intercepted) for v in by_run.values())
            gb_interval = mean_interval(gb, bounds=PERCENT) if gb else None
        failures = [r for r in flat if not r.intercepted]
        share: float | None = None
        if failures and all(r.reachable is not None for r in failures):
            share = sum(r.reachable is False for r in failures) / len(failures)
        out[selector] = SelectorSummary(
            selector, len(by_run), len(flat),
            mean_interval(list(interceptions.values()), bounds=PERCENT),
            gb_interval, gb_trials,
            sum(r.outcome == "goal" for r in flat), mean_interval(list(goals.values()), bounds=PERCENT),
            mean_interval(list(ms.values()), bounds=NON_NEGATIVE),
            len(flat) - len(failures), len(failures), share, interceptions, ms,
        )
    return out


def reachability_ceiling(rows_by_selector: Mapping[str, Iterable[TrialRow]]) -> Ceiling | None:
    """% of trials per run that the ceiling does not prove out of reach, read from ``perfect``'s
    rows if recorded there, else from the first selector whose rows record it; None if none does."""
    order = sorted(rows_by_selector, key=lambda name: name != "perfect")  # perfect first, else as given
    for name in order:
        rows = list(rows_by_selector[name])
        if rows and all(r.reachable is not None for r in rows):
            per_run = _per_run(_by_run(rows), lambda v: _pct(v, lambda r: bool(r.reachable)))
            return Ceiling(name, len(per_run), mean_interval(list(per_run.values()), bounds=PERCENT), per_run)
    return None


def comparisons(summary: Mapping[str, SelectorSummary], against: str = "coordinated") -> dict[str, dict[str, float]]:
    """Two-sided paired t-tests of ``against`` vs every other selector, on interceptions and reasoning time."""
    if against not in summary:
        return {}
    base = summary[against]
    out: dict[str, dict[str, float]] = {}
    for name, s in summary.items():
        if name == against:
            continue
        out[name] = {
            "interceptions_diff_pct": base.interceptions.mean - s.interceptions.mean,
            "interceptions_p": paired_test(*paired(base.per_run_interceptions, s.per_run_interceptions)),
            "time_ratio": base.reasoning_ms.mean / s.reasoning_ms.mean if s.reasoning_ms.mean else math.nan,
            "time_p": paired_test(*paired(base.per_run_ms, s.per_run_ms)),
        }
    return out


# --------------------------------------------------------------------------- verdicts

# The verdict of a claim is one of these strings, or "too few runs (n)" when it was tested on
# fewer than MIN_RUNS paired runs, or "not rejected (n runs)" for a "not worse" claim whose
# estimate falls short without being significantly worse; ``holds`` is True exactly when the
# verdict is HOLDS, and None (not tested) for the verdicts ``tested`` says are untested.
HOLDS = "holds"
NOT_TESTED = "not tested (fewer than 2 paired runs)"
# Fewer paired runs than this and a claim is not judged at all: a one-sided paired t-test at 5%
# on 2-4 runs (t critical 6.3 to 2.4) has almost no power against the differences of a few points
# that separate runs of 100 trials, so "not significant" there says nothing, and a "not worse"
# claim would "hold" merely because nothing could reject it (`reproduce --quick`'s 2 runs).
MIN_RUNS = 5
# Verdicts that start so were not tested (``holds`` None), whatever follows.
UNTESTED = ("not tested", "not recorded", "too few runs")


def too_few_runs(runs: int) -> str:
    return f"too few runs ({runs})"


def tested(verdict: str) -> bool:
    return not verdict.startswith(UNTESTED)


def holds_of(verdict: str) -> bool | None:
    """A claim's ``holds`` field: True only for HOLDS, None when it was not tested."""
    return verdict == HOLDS if tested(verdict) else None


def beats_verdict(p: float, estimate: float, runs: int, not_significant: str = "higher, not significant") -> str:
    """"a beats b" on ``runs`` paired runs: the one-sided paired test at 5%; else say whether
    the point estimate at least points the claimed way (``estimate`` > 0 means it does:
    ``not_significant``, else "fails")."""
    if runs < MIN_RUNS:
        return too_few_runs(runs)
    if not math.isfinite(p):
        return NOT_TESTED
    if p < SIGNIFICANCE:
        return HOLDS
    return not_significant if estimate > 0 else "fails"


def not_worse_verdict(p_worse: float, falls_short: bool, runs: int) -> str:
    """"a is not worse than b" on ``runs`` paired runs: fails if the one-sided paired test of
    worse is significant at 5%; else holds if the estimate is on the claimed side, and if it
    ``falls_short`` (below the claim's threshold, not significantly) is only "not rejected":
    no evidence against it is not evidence for it."""
    if runs < MIN_RUNS:
        return too_few_runs(runs)
    if not math.isfinite(p_worse):
        return NOT_TESTED
    if p_worse < SIGNIFICANCE:
        return "fails (significantly worse)"
    return f"not rejected ({runs} runs)" if falls_short else HOLDS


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
