"""Algorithm selection on an ASlib scenario with the selection core's learners, scored fairly.

What makes the score comparable with published selectors (Bischl et al. 2016, LLAMA):

- the scenario's own folds (every repetition of cv.arff), the learner fitted on the training
  folds only and scored on the held-out fold;
- the feature costs charged: a selector first computes the features of the scenario's default
  steps (and the steps they require), so its time on an instance is their cost plus the chosen
  algorithm's runtime, PAR10 if that exceeds the cutoff; an instance a feature step solved
  (feature_runstatus ``presolved``) costs the steps computed until then. The VBS and SBS
  compute no features and are never charged;
- the learners fit on the charged losses of the training instances (what their choices would
  really have cost there), which uses nothing of the test fold;
- hyperparameters and the learner itself chosen inside each training fold (``auto``);
- repetitions with their own seeds (``selection_seed``), averaged, their spread reported.

Everything is computed on a loss to minimise (the measure, negated where the scenario
maximises it) and turned back into the measure's own sign when reported.
"""

from __future__ import annotations

from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from delibctl.aslib.scenario import Scenario
from delibctl.seeding import selection_seed
from delibctl.selection import presolve
from delibctl.selection.crossval import AutoModel
from delibctl.selection.learner import Learner
from delibctl.selection.presolve import (
    DEFAULT_ENTRIES,
    DEFAULT_PICK,
    Presolver,
    Schedules,
    budgets,
    check_budget,
    check_entries,
    check_pick,
    offsets,
)

PAR_FACTOR = 10.0  # PAR10: a failed or timed-out run costs ten times the cutoff


def loss_matrix(sc: Scenario, measure: int, charge: np.ndarray | None = None) -> np.ndarray:
    """(instances, algorithms) loss of every algorithm on every instance, repetitions averaged.

    runtime: PAR10 (a run not "ok", without a value, or over the cutoff costs 10 x cutoff);
    ``charge`` (seconds per instance, the feature cost) is added to each run's time before the
    cutoff is applied. solution_quality: the value; a run not "ok" or without a value gets the
    worst value any ok run of the scenario reached (there is no cutoff to penalise against),
    and nothing is charged. An instance x algorithm pair with no run at all is penalised the
    same way.
    """
    values = sc.run_values[:, measure].copy()
    good = sc.run_ok & np.isfinite(values)
    sign = -1.0 if sc.maximize[measure] else 1.0
    if sc.performance_types[measure] == "runtime":
        assert sc.cutoff_time is not None  # parse_scenario requires it
        penalty = PAR_FACTOR * sc.cutoff_time
        if charge is not None:
            values = values + charge[sc.run_instance]
        good &= values <= sc.cutoff_time
    else:
        if not good.any():
            raise ValueError(f"{sc.measures[measure]}: no run of the scenario is ok")
        penalty = float(np.max(sign * values[good]))
    loss = np.where(good, sign * np.nan_to_num(values), penalty)
    shape = (len(sc.instances), len(sc.algorithms))
    sums, counts = np.zeros(shape), np.zeros(shape)
    np.add.at(sums, (sc.run_instance, sc.run_algorithm), loss)
    np.add.at(counts, (sc.run_instance, sc.run_algorithm), 1)
    return np.where(counts > 0, sums / np.maximum(counts, 1), penalty)


def used_steps(sc: Scenario, steps: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The feature steps a selector computes: ``steps`` (default: the scenario's default steps)
    and every step they require, in description order."""
    wanted = list(sc.default_steps if steps is None else steps)
    for step in wanted:
        if step not in sc.step_provides:
            raise ValueError(f"--steps: unknown feature step {step!r} (this scenario's: {', '.join(sc.feature_steps)})")
    closed: set[str] = set()
    while wanted:
        step = wanted.pop()
        if step not in closed:
            closed.add(step)
            wanted.extend(sc.step_requires.get(step, ()))
    return tuple(s for s in sc.feature_steps if s in closed)


def feature_columns(sc: Scenario, steps: tuple[str, ...]) -> np.ndarray:
    """The feature columns the steps provide (every column where the scenario lists no steps)."""
    if not sc.feature_steps:
        return np.arange(len(sc.features))
    provided = {f for s in steps for f in sc.step_provides[s]}
    return np.array([i for i, f in enumerate(sc.features) if f in provided], dtype=np.int64)


def feature_charge(sc: Scenario, steps: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Per instance, the feature cost a selector pays and whether a step solved it (presolved).

    Steps are computed in description order; an instance one of them presolves costs the steps
    up to that one. An unknown cost ('?') counts 0. Without feature_costs.arff nothing is charged."""
    n = len(sc.instances)
    idx = [sc.feature_steps.index(s) for s in steps]
    costs = np.nan_to_num(sc.step_costs[:, idx], nan=0.0) if sc.step_costs is not None and steps else None
    cost = np.zeros(n) if costs is None else costs.sum(axis=1)
    presolved = np.zeros(n, dtype=bool)
    if sc.presolved is not None and steps:
        solved = sc.presolved[:, idx]
        presolved = np.asarray(solved.any(axis=1), dtype=bool)
        if costs is not None:
            first = np.argmax(solved, axis=1)  # the first presolving step in order
            upto = np.cumsum(costs, axis=1)[np.arange(n), first]
            cost = np.where(presolved, upto, cost)
    return cost, presolved


@dataclass(frozen=True)
class Setup:
    """What a selector is scored on: its features, its charged losses, the uncharged ones, and
    with a pre-solver what every algorithm costs after each budget tried is spent."""

    features: np.ndarray  # (instances, used features)
    loss: np.ndarray  # uncharged: the VBS, the SBS
    charged: np.ndarray  # what a selector pays per instance x algorithm
    steps: tuple[str, ...]
    charges: bool  # whether anything is charged (a runtime measure and feature costs)
    presolved: int
    cost: np.ndarray | None = None  # a second measure, for the paper's tolerance rule
    budgets: tuple[float, ...] = ()  # pre-solving budgets tried (seconds); () without --presolve
    # per time a schedule may have spent (presolve.offsets: the budgets, then two entries' totals):
    after: tuple[np.ndarray, ...] = ()  # that time, the features, the algorithm
    after_plain: tuple[np.ndarray, ...] = ()  # that time and the algorithm (no features)
    presolve_pick: str = DEFAULT_PICK  # presolve.choose's rule
    presolve_entries: int = 1  # pre-solvers a schedule may hold

    def paid(self, uses_features: bool) -> np.ndarray:
        return self.charged if uses_features else self.loss

    def afters(self, uses_features: bool) -> tuple[np.ndarray, ...]:
        return self.after if uses_features else self.after_plain

    def after_for(self, uses_features: bool, pre: Presolver) -> np.ndarray:
        """What every algorithm costs once ``pre``'s budgets are spent (the features too, if used)."""
        return presolve.afters_by_spent(self.afters(uses_features), self.budgets, self.presolve_entries)[pre.spent]


def charged_loss(sc: Scenario, m: int, cost: np.ndarray, presolved: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """Every algorithm's loss after ``offset`` seconds already spent (a pre-solver's budget) and
    the features computed (``cost`` per instance): an instance a feature step solved costs the
    time to that step, PAR10 for a run or a feature computation that ends beyond the cutoff."""
    assert sc.cutoff_time is not None
    charged = loss_matrix(sc, m, charge=cost + offset)
    spent = cost + offset
    solved_by_features = np.where(spent <= sc.cutoff_time, spent, PAR_FACTOR * sc.cutoff_time)
    return np.where(presolved[:, None], solved_by_features[:, None], charged)


def setup(sc: Scenario, measure: str | None = None, steps: tuple[str, ...] | None = None,
          charge_costs: bool = True, cost_measure: str | None = None, presolve: float = 0.0,
          presolve_pick: str = DEFAULT_PICK, presolve_entries: int = DEFAULT_ENTRIES) -> Setup:
    """The matrices a selector is scored on; ``cost_measure`` adds a second measure as the cost
    the tolerance rule minimises (the scenario's second measure when it is not named);
    ``presolve`` > 0 (the largest budget as a fraction of the cutoff) adds what every algorithm
    costs after each pre-solving budget (``presolve.budgets``), and with ``presolve_entries`` 2
    after each two budgets' total (``presolve.offsets``)."""
    m = sc.measure_index(measure)
    c = sc.measure_index(cost_measure) if cost_measure is not None else (1 if m == 0 and len(sc.measures) > 1 else None)
    if c == m:
        raise ValueError("--cost-measure: must differ from --measure")
    loss = loss_matrix(sc, m)
    used = used_steps(sc, steps) if sc.feature_steps else ()
    cols = feature_columns(sc, used)
    if len(cols) == 0:
        raise ValueError("the chosen feature steps provide no feature of feature_values.arff")
    runtime = sc.performance_types[m] == "runtime"
    if presolve and not runtime:
        raise ValueError(f"--presolve: needs a runtime measure with a cutoff ({sc.measures[m]} is "
                         f"{sc.performance_types[m]})")
    check_pick(presolve_pick)
    check_entries(presolve_entries)
    if presolve:
        check_budget(presolve)
    n = len(sc.instances)
    charged, presolved_n = loss, 0
    charges = runtime and charge_costs and sc.step_costs is not None
    cost, presolved = np.zeros(n), np.zeros(n, dtype=bool)
    if runtime and charge_costs:
        cost, presolved = feature_charge(sc, used)
        charged = charged_loss(sc, m, cost, presolved)
        presolved_n = int(presolved.sum())
        charges = charges or presolved_n > 0
    tried: tuple[float, ...] = ()
    after: tuple[np.ndarray, ...] = ()
    after_plain: tuple[np.ndarray, ...] = ()
    if presolve:
        assert sc.cutoff_time is not None
        tried = budgets(sc.cutoff_time, presolve)
        none = np.zeros(n, dtype=bool)
        spent = offsets(tried, presolve_entries)
        after = tuple(charged_loss(sc, m, cost, presolved, b) for b in spent)
        after_plain = tuple(charged_loss(sc, m, np.zeros(n), none, b) for b in spent)
    second = None if c is None else loss_matrix(sc, c)
    return Setup(sc.feature_values[:, cols], loss, charged, used, charges, presolved_n, second, tried, after, after_plain,
                 presolve_pick, presolve_entries)


@dataclass(frozen=True)
class Fold:
    """One outer fold's outcome: its test rows, what each costs, the training folds' single
    best, what ``auto`` chose, and the pre-solver (NONE without one)."""

    rows: np.ndarray
    paid: np.ndarray
    sbs: int
    auto: str | None
    pre: Presolver
    by_pre: int  # test rows the pre-solver solved


def _fold_task(args: tuple[Learner, Setup, np.ndarray, int, int]) -> Fold:
    """One outer fold: fit on the training folds, choose on the test fold (a process-pool task);
    with pre-solving budgets, the pre-solver searched on the training rows' held-out choices."""
    learner, st, fold_of, fold, seed = args
    test = fold_of == fold
    paid = st.paid(learner.uses_features)
    second = None if st.cost is None else st.cost[~test]
    pre = presolve.NONE
    if st.budgets:
        schedules = Schedules(st.loss[~test], tuple(a[~test] for a in st.afters(learner.uses_features)), st.budgets,
                              st.presolve_pick, st.presolve_entries)
        model, pre = learner.fit_scheduled(st.features[~test], paid[~test], seed, second, schedules)
    else:
        model = learner.fit(st.features[~test], paid[~test], seed, second)
    chosen = model.choose(st.features[test])
    sbs = int(np.argmin(st.loss[~test].mean(axis=0)))
    picked = model.choice.chosen if isinstance(model, AutoModel) else None
    after = paid if pre.algorithm is None else st.after_for(learner.uses_features, pre)
    cost = presolve.schedule_loss(st.loss[test], after[test], paid[test], chosen, pre)
    by_pre = int(presolve.solved_by(st.loss[test], pre).sum())
    return Fold(np.flatnonzero(test), cost, sbs, picked, pre, by_pre)


@dataclass(frozen=True)
class Result:
    """A scenario's scores on the test folds, in the measure's own units (mean per instance)."""

    scenario: str
    measure: str
    maximize: bool
    par10: bool
    instances: int
    algorithms: int
    features: int
    features_used: int
    steps: tuple[str, ...]
    costs_charged: bool
    presolved: int
    cv_repetitions: int
    repetitions: int
    seed: int
    vbs: float
    sbs: float  # the single best on every instance (what ASlib's pages list as the SBS)
    sbs_name: str
    sbs_folds: float  # the training folds' single best, scored on the test folds
    selector_name: str
    learner: str  # the learner's registered name (``selector_name`` describes its settings)
    selector: float  # mean over the repetitions
    selector_runs: tuple[float, ...]  # one per repetition
    chosen: dict[str, int] = field(default_factory=dict)  # auto: how often each learner was chosen
    presolve: float = 0.0  # the largest pre-solving budget tried, a fraction of the cutoff; 0: none
    presolve_pick: str = DEFAULT_PICK
    presolve_entries: int = DEFAULT_ENTRIES  # pre-solvers a schedule may hold
    presolvers: dict[str, int] = field(default_factory=dict)  # per outer fold fit: the pre-solver chosen
    solved_by_presolver: float = 0.0  # test instances the pre-solvers solved, per CV repetition and fit

    def gap_of(self, score: float, sbs: float | None = None) -> float | None:
        """(SBS - score) / (SBS - VBS), the overall SBS unless another is given; negative when
        the score is worse than the SBS (never clipped); None when SBS = VBS."""
        sbs = self.sbs if sbs is None else sbs
        gap = sbs - self.vbs
        return None if abs(gap) <= 1e-12 * max(1.0, abs(sbs)) else (sbs - score) / gap

    @property
    def gap_closed(self) -> float | None:
        """The selector's gap closed against the overall SBS, as the published figures are."""
        return self.gap_of(self.selector)

    @property
    def gap_closed_folds(self) -> float | None:
        """The same against the training folds' SBS (the single best a selector could know)."""
        return self.gap_of(self.selector, self.sbs_folds)

    @property
    def selector_sd(self) -> float | None:
        return float(np.std(self.selector_runs, ddof=1)) if len(self.selector_runs) > 1 else None

    def facts(self) -> dict[str, object]:
        """What the scenario and its baselines are (the same for every selector)."""
        return {
            "scenario": self.scenario, "measure": self.measure, "maximize": self.maximize, "par10": self.par10,
            "instances": self.instances, "algorithms": self.algorithms, "features": self.features,
            "features_used": self.features_used, "feature_steps": list(self.steps),
            "feature_costs_charged": self.costs_charged, "presolved_instances": self.presolved,
            "cv_repetitions": self.cv_repetitions, "repetitions": self.repetitions, "seed": self.seed,
            "vbs": self.vbs, "sbs": self.sbs, "sbs_algorithm": self.sbs_name, "sbs_folds": self.sbs_folds,
        }

    def scores(self) -> dict[str, object]:
        """The selector's figures."""
        return {
            "selector": self.selector_name, "score": self.selector, "scores": list(self.selector_runs),
            "sd": self.selector_sd, "gap_closed": self.gap_closed, "gap_closed_folds": self.gap_closed_folds,
            "auto_chose": self.chosen, "presolve_budget": self.presolve or None,
            "presolve_pick": self.presolve_pick if self.presolve else None,
            "presolve_entries": self.presolve_entries if self.presolve else None,
            "presolvers": self.presolvers if self.presolve else None,
            "solved_by_presolver": self.solved_by_presolver if self.presolve else None,
        }


def evaluate(sc: Scenario, learner: Learner, *, measure: str | None = None, steps: tuple[str, ...] | None = None,
             charge_costs: bool = True, cost_measure: str | None = None, repetitions: int = 1, seed: int = 1,
             jobs: int = 1, presolve: float = 0.0, presolve_pick: str = DEFAULT_PICK,
             presolve_entries: int = DEFAULT_ENTRIES) -> Result:
    """Cross-validate ``learner`` on the scenario's folds: every CV repetition of cv.arff, and
    ``repetitions`` fits with their own seeds (for a learner with randomness), averaged.
    ``presolve`` > 0: a pre-solver (or none) chosen per fold on the training rows, budgets up to
    that fraction of the cutoff, scored as the OASC validator scores a schedule; ``presolve_entries``:
    how many pre-solvers a schedule may hold (2, the default: together within that budget)."""
    if repetitions < 1:
        raise ValueError(f"--repetitions: must be at least 1, got {repetitions}")
    m = sc.measure_index(measure)
    st = setup(sc, measure, steps, charge_costs, cost_measure, presolve, presolve_pick, presolve_entries)
    sign = -1.0 if sc.maximize[m] else 1.0
    best_overall = int(np.argmin(st.loss.mean(axis=0)))
    where = [(rep, cv, int(fold)) for rep in range(repetitions) for cv in sorted(sc.folds)
             for fold in np.unique(sc.folds[cv])]
    tasks = [(learner, st, sc.folds[cv], fold, selection_seed(seed, rep, cv, fold)) for rep, cv, fold in where]
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            done = list(pool.map(_fold_task, tasks))
    else:
        done = [_fold_task(t) for t in tasks]
    per_rep: dict[int, list[float]] = {}
    sbs_scores: list[float] = []
    chosen: Counter[str] = Counter()
    presolvers: Counter[str] = Counter()
    by_pre = 0
    for (rep, _, _), f in zip(where, done):
        per_rep.setdefault(rep, []).append(float(f.paid.sum()))
        if rep == 0:
            sbs_scores.append(float(st.loss[f.rows, f.sbs].sum()))
        if f.auto is not None:
            chosen[f.auto] += 1
        presolvers[f.pre.name(sc.algorithms)] += 1
        by_pre += f.by_pre
    n_cv = len(sc.folds)
    runs = tuple(sign * sum(v) / (len(st.loss) * n_cv) for _, v in sorted(per_rep.items()))
    return Result(
        scenario=sc.name, measure=sc.measures[m], maximize=sc.maximize[m],
        par10=sc.performance_types[m] == "runtime", instances=len(sc.instances), algorithms=len(sc.algorithms),
        features=len(sc.features), features_used=st.features.shape[1], steps=st.steps, costs_charged=st.charges,
        presolved=st.presolved, cv_repetitions=n_cv, repetitions=repetitions, seed=seed,
        vbs=sign * float(st.loss.min(axis=1).mean()), sbs=sign * float(st.loss[:, best_overall].mean()),
        sbs_name=sc.algorithms[best_overall], sbs_folds=sign * sum(sbs_scores) / (len(st.loss) * n_cv),
        selector_name=learner.describe() + (presolve_words(presolve, presolve_pick, presolve_entries) if presolve else ""),
        learner=learner.name, selector=float(np.mean(runs)), selector_runs=runs, chosen=dict(chosen),
        presolve=presolve, presolve_pick=presolve_pick, presolve_entries=presolve_entries,
        presolvers=dict(presolvers) if presolve else {},
        solved_by_presolver=by_pre / (n_cv * repetitions),
    )


def presolve_words(presolve: float, pick: str, entries: int) -> str:
    """What a selector's name says of its schedule: " after a pre-solver (up to 0.1 x cutoff)"."""
    what = "a pre-solver" if entries == 1 else f"up to {entries} pre-solvers"
    return f" after {what} (up to {presolve:g} x cutoff" + (f", pick={pick})" if pick != DEFAULT_PICK else ")")
