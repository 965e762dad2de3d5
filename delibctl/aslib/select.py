"""Algorithm selection on an ASlib scenario the way the coordinator selects a process.

An instance's features become a problem class as the preprocessor makes one: each numeric
feature falls into one of K bins, and the class is the mixed-radix number of the bins. The
"profiles" are the mean loss of every algorithm in every class over the training folds; the
coordinator's rules then choose per test instance, with the coordinator's fallback to the
algorithm's pooled mean (over all training instances) for a class the training folds never saw.

Everything is computed on a loss to minimise (the measure, negated where the scenario
maximises it) and turned back into the measure's own sign when reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from delibctl.aslib.scenario import Scenario

PAR_FACTOR = 10.0  # PAR10: a failed or timed-out run costs ten times the cutoff
# A class needs this many training instances per class on average: at most
# n_train / MIN_PER_CLASS classes, so that most classes learn from a few instances.
MIN_PER_CLASS = 5
SELECTORS = ("best", "tolerance", "sbs")


def loss_matrix(sc: Scenario, measure: int) -> np.ndarray:
    """(instances, algorithms) loss of every algorithm on every instance, repetitions averaged.

    runtime: PAR10 (a run not "ok", without a value, or over the cutoff costs 10 x cutoff).
    solution_quality: the value; a run not "ok" or without a value gets the worst value any
    ok run of the scenario reached (there is no cutoff to penalise against). An
    instance x algorithm pair with no run at all is penalised the same way.
    """
    values = sc.run_values[:, measure].copy()
    good = sc.run_ok & np.isfinite(values)
    sign = -1.0 if sc.maximize[measure] else 1.0
    if sc.performance_types[measure] == "runtime":
        assert sc.cutoff_time is not None  # parse_scenario requires it
        penalty = PAR_FACTOR * sc.cutoff_time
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


def bin_edges(values: np.ndarray, k: int) -> np.ndarray:
    """Inner edges of K equal-frequency bins of the known values (fewer where values tie)."""
    known = values[np.isfinite(values)]
    if known.size == 0:
        return np.empty(0)
    edges = np.unique(np.quantile(known, np.arange(1, k) / k))
    return edges[edges > known.min()]  # a bin below the smallest value would stay empty


def bins_of(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Each value's bin (0..len(edges)); a missing value gets a bin of its own after them."""
    out = np.searchsorted(edges, np.nan_to_num(values), side="right")
    return np.where(np.isfinite(values), out, len(edges) + 1)


@dataclass(frozen=True)
class Classes:
    """The features chosen for a training set and their bins: a class layout learnt from data.

    A feature's bins are its equal-frequency bins, plus a bin for "missing" where the training
    instances had missing values. A test instance outside these (missing where no training
    instance was) is in no class (-1): the selector falls back to the pooled profile."""

    features: tuple[int, ...]
    edges: tuple[np.ndarray, ...]
    sizes: tuple[int, ...]

    @property
    def count(self) -> int:
        return int(np.prod(self.sizes)) if self.sizes else 1

    def classify(self, values: np.ndarray) -> np.ndarray:
        index = np.zeros(len(values), dtype=np.int64)
        outside = np.zeros(len(values), dtype=bool)
        for f, edges, size in zip(self.features, self.edges, self.sizes):
            b = bins_of(values[:, f], edges)
            outside |= b >= size
            index = index * size + np.minimum(b, size - 1)
        return np.where(outside, -1, index)


def one_feature_loss(bins: np.ndarray, loss: np.ndarray) -> float:
    """Mean training loss of choosing, per bin, the algorithm best on that bin."""
    total = 0.0
    for b in np.unique(bins):
        total += loss[bins == b].sum(axis=0).min()
    return total / len(loss)


def choose_classes(values: np.ndarray, loss: np.ndarray, k: int) -> Classes:
    """The layout for training instances (``values``, ``loss``): K bins per feature, features
    ranked by how well a one-feature selector does on the training instances (most
    informative first; ties to the earlier feature), taken in that order while the number of
    classes stays within n_train / MIN_PER_CLASS. Constant features are left out."""
    cap = max(1, len(loss) // MIN_PER_CLASS)
    ranked: list[tuple[float, int, np.ndarray, int]] = []
    for f in range(values.shape[1]):
        edges = bin_edges(values[:, f], k)
        bins = bins_of(values[:, f], edges)
        if len(np.unique(bins)) < 2:
            continue
        size = len(edges) + 2 if np.isnan(values[:, f]).any() else len(edges) + 1
        ranked.append((one_feature_loss(bins, loss), f, edges, size))
    ranked.sort(key=lambda r: (r[0], r[1]))
    chosen: list[tuple[int, np.ndarray, int]] = []
    count = 1
    for _, f, edges, size in ranked:
        if count * size <= cap:
            chosen.append((f, edges, size))
            count *= size
    return Classes(tuple(f for f, _, _ in chosen), tuple(e for _, e, _ in chosen), tuple(n for _, _, n in chosen))


@dataclass(frozen=True)
class Profiles:
    """Mean training loss per (class, algorithm), and per algorithm over every class (pooled)."""

    classes: Classes
    means: np.ndarray  # (classes, algorithms); NaN where the class has no training instance
    pooled: np.ndarray  # (algorithms,)

    @staticmethod
    def learn(classes: Classes, cls: np.ndarray, loss: np.ndarray) -> "Profiles":
        sums = np.zeros((classes.count, loss.shape[1]))
        np.add.at(sums, cls, loss)
        n = np.bincount(cls, minlength=classes.count)[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(n > 0, sums / np.maximum(n, 1), np.nan)
        return Profiles(classes, means, loss.mean(axis=0))

    def table(self, cls: np.ndarray) -> np.ndarray:
        """Each instance's Q per algorithm: its class's, or the pooled one (unseen class)."""
        own = self.means[np.maximum(cls, 0)]
        unseen = (cls < 0)[:, None] | np.isnan(own)
        return np.where(unseen, self.pooled[None, :], own)


def select(profiles: Profiles, cls: np.ndarray, rule: str, *, cost: np.ndarray | None = None,
           tolerance: float = 0.0) -> np.ndarray:
    """The algorithm chosen for each instance of classes ``cls``.

    best: the lowest expected loss (the coordinator's ``best`` rule); ties to the better pooled
    mean. tolerance: the paper's rule, the cheapest (lowest expected ``cost``, a second
    measure learnt the same way) among the algorithms within ``tolerance`` of the best.
    sbs: the algorithm with the best pooled mean, whatever the class.
    """
    q = profiles.table(cls)
    if rule == "sbs":
        return np.full(len(cls), int(np.argmin(profiles.pooled)))
    if rule == "best":
        order = np.lexsort((np.broadcast_to(profiles.pooled, q.shape), q), axis=1)  # q first, then pooled
        return order[:, 0].astype(np.int64)
    if rule == "tolerance":
        if cost is None:
            raise ValueError("--selector tolerance: needs a cost (a second performance measure)")
        within = q <= q.min(axis=1, keepdims=True) + tolerance
        return np.argmin(np.where(within, cost, np.inf), axis=1)
    raise ValueError(f"--selector: unknown {rule!r} (choose from {', '.join(SELECTORS)})")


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
    repetitions: int
    vbs: float
    sbs: float  # the training folds' single best, scored on the test folds
    sbs_overall: float  # the single best on every instance (what ASlib's pages list)
    sbs_overall_name: str
    selector: float
    selector_name: str
    classes: float  # mean number of classes of the folds' layouts
    features_used: list[list[str]]  # per fold (first CV repetition), the features its classes use

    @property
    def gap_closed(self) -> float | None:
        """(SBS - selector) / (SBS - VBS); None when the SBS already is the VBS."""
        gap = self.sbs - self.vbs
        return None if abs(gap) <= 1e-12 * max(1.0, abs(self.sbs)) else (self.sbs - self.selector) / gap

    def as_dict(self) -> dict[str, object]:
        return {
            "scenario": self.scenario, "measure": self.measure, "maximize": self.maximize, "par10": self.par10,
            "instances": self.instances, "algorithms": self.algorithms, "features": self.features,
            "cv_repetitions": self.repetitions, "vbs": self.vbs, "sbs": self.sbs, "sbs_overall": self.sbs_overall,
            "sbs_overall_algorithm": self.sbs_overall_name, "selector": self.selector_name,
            "selector_score": self.selector, "gap_closed": self.gap_closed, "mean_classes": self.classes,
            "features_used": self.features_used,
        }


def evaluate(sc: Scenario, *, k: int = 3, rule: str = "best", measure: str | None = None,
             cost_measure: str | None = None, tolerance: float = 0.0) -> Result:
    """Cross-validate the selector on the scenario's folds (every CV repetition, averaged)."""
    if k < 2:
        raise ValueError(f"--bins: must be at least 2, got {k}")
    if rule not in SELECTORS:
        raise ValueError(f"--selector: unknown {rule!r} (choose from {', '.join(SELECTORS)})")
    m = sc.measure_index(measure)
    loss = loss_matrix(sc, m)
    cost = None
    if rule == "tolerance":
        c = sc.measure_index(cost_measure) if cost_measure is not None else (1 if len(sc.measures) > 1 else None)
        if c is None or c == m:
            raise ValueError("--selector tolerance: needs a second performance measure as the cost")
        cost = loss_matrix(sc, c)
    sign = -1.0 if sc.maximize[m] else 1.0
    best_overall = int(np.argmin(loss.mean(axis=0)))
    sbs_scores, sel_scores, class_counts = [], [], []
    features_used: list[list[str]] = []
    for rep in sorted(sc.folds):
        fold_of = sc.folds[rep]
        sbs_loss = np.empty(len(loss))
        sel_loss = np.empty(len(loss))
        for fold in np.unique(fold_of):
            test, train = fold_of == fold, fold_of != fold
            classes = choose_classes(sc.feature_values[train], loss[train], k)
            profiles = Profiles.learn(classes, classes.classify(sc.feature_values[train]), loss[train])
            test_cls = classes.classify(sc.feature_values[test])
            fold_cost = None
            if cost is not None:
                cost_profiles = Profiles.learn(classes, classes.classify(sc.feature_values[train]), cost[train])
                fold_cost = cost_profiles.table(test_cls)
            chosen = select(profiles, test_cls, rule, cost=fold_cost, tolerance=tolerance)
            rows = np.flatnonzero(test)
            sel_loss[rows] = loss[rows, chosen]
            sbs_loss[rows] = loss[rows, int(np.argmin(profiles.pooled))]
            class_counts.append(classes.count)
            if rep == min(sc.folds):
                features_used.append([sc.features[f] for f in classes.features])
        sbs_scores.append(sbs_loss.mean())
        sel_scores.append(sel_loss.mean())
    return Result(
        scenario=sc.name, measure=sc.measures[m], maximize=sc.maximize[m],
        par10=sc.performance_types[m] == "runtime", instances=len(sc.instances), algorithms=len(sc.algorithms),
        features=len(sc.features), repetitions=len(sc.folds),
        vbs=sign * float(loss.min(axis=1).mean()), sbs=sign * float(np.mean(sbs_scores)),
        sbs_overall=sign * float(loss[:, best_overall].mean()), sbs_overall_name=sc.algorithms[best_overall],
        selector=sign * float(np.mean(sel_scores)), selector_name=rule, classes=float(np.mean(class_counts)),
        features_used=features_used,
    )
