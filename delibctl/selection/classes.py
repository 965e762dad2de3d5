"""The paper's selection over a class table, with the classes made from features by binning.

An instance's features become a problem class as the preprocessor makes one: each numeric
feature falls into one of K bins, and the class is the mixed-radix number of the bins. The
profiles are the mean loss of every arm in every class over the training instances; the rule
then chooses per instance, with the coordinator's fallback to the arm's pooled mean for a class
the training instances never showed. ``bins`` is that learner; ``sbs`` the single best arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delibctl.selection.learner import Learner, Model, arm_means, lowest

# A class needs this many training instances on average: at most n_train / MIN_PER_CLASS
# classes, so that most classes learn from a few instances.
MIN_PER_CLASS = 5
RULES = ("best", "tolerance", "sbs")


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
    """Mean training loss of choosing, per bin, the arm best on that bin."""
    total = 0.0
    for b in np.unique(bins):
        total += float(np.nan_to_num(loss[bins == b], nan=0.0).sum(axis=0).min())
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
    """Mean training loss per (class, arm), and per arm over every class (pooled): the
    paper's profile table Q(class, arm) with a plain mean (instances have no order)."""

    means: np.ndarray  # (classes, arms); NaN where the class has no scored training instance
    pooled: np.ndarray  # (arms,)

    @staticmethod
    def learn(count: int, cls: np.ndarray, loss: np.ndarray) -> Profiles:
        scored = np.isfinite(loss)
        sums = np.zeros((count, loss.shape[1]))
        n = np.zeros((count, loss.shape[1]))
        np.add.at(sums, cls, np.where(scored, loss, 0.0))
        np.add.at(n, cls, scored.astype(float))
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(n > 0, sums / np.maximum(n, 1), np.nan)
        return Profiles(means, arm_means(loss))

    def table(self, cls: np.ndarray) -> np.ndarray:
        """Each instance's Q per arm: its class's, or the pooled one (an unseen class)."""
        own = self.means[np.maximum(cls, 0)]
        unseen = (cls < 0)[:, None] | np.isnan(own)
        return np.where(unseen, self.pooled[None, :], own)


def select(profiles: Profiles, cls: np.ndarray, rule: str, *, cost: np.ndarray | None = None,
           tolerance: float = 0.0) -> np.ndarray:
    """The arm chosen for each instance of classes ``cls``.

    best: the lowest expected loss (the coordinator's ``best`` rule); ties to the better pooled
    mean. tolerance: the paper's rule, the cheapest (lowest expected ``cost``, a second
    measure learnt the same way) among the arms within ``tolerance`` of the best.
    sbs: the arm with the best pooled mean, whatever the class.
    """
    q = profiles.table(cls)
    if rule == "sbs":
        return np.full(len(cls), int(np.argmin(profiles.pooled)))
    if rule == "best":
        return lowest(q, profiles.pooled)
    if rule == "tolerance":
        if cost is None:
            raise ValueError("--rule tolerance: needs a cost (a second performance measure)")
        within = q <= q.min(axis=1, keepdims=True) + tolerance
        return np.argmin(np.where(within, cost, np.inf), axis=1)
    raise ValueError(f"rule: unknown {rule!r} (choose from {', '.join(RULES)})")


@dataclass(frozen=True)
class Rule:
    """The paper's selection rule over a profile table: ``best``, or ``tolerance`` (the cheapest
    arm, by a second table of cost, within ``tolerance`` of the best)."""

    name: str = "best"
    tolerance: float = 0.0

    def __post_init__(self) -> None:
        if self.name not in ("best", "tolerance"):
            raise ValueError(f"--rule: unknown {self.name!r} (best or tolerance)")
        if not self.tolerance >= 0:
            raise ValueError(f"--tolerance: must be at least 0, got {self.tolerance}")

    def costs(self, count: int, cls: np.ndarray, cost: np.ndarray | None) -> Profiles | None:
        """The cost table the rule needs, learnt like the profiles (None for ``best``)."""
        if self.name == "best":
            return None
        if cost is None:
            raise ValueError("--rule tolerance: needs a cost (a second performance measure)")
        return Profiles.learn(count, cls, cost)

    def apply(self, profiles: Profiles, cls: np.ndarray, costs: Profiles | None) -> np.ndarray:
        table = None if costs is None else costs.table(cls)
        return select(profiles, cls, self.name, cost=table, tolerance=self.tolerance)


@dataclass(frozen=True)
class TableModel(Model):
    classes: Classes
    profiles: Profiles
    rule: Rule
    costs: Profiles | None

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.rule.apply(self.profiles, self.classes.classify(features), self.costs)


class BinsLearner(Learner):
    """The coordinator's rule on binned features (``bins``: K per feature, default 3)."""

    name = "bins"
    summary = "the paper's class table over features binned K ways (default)"
    grid = ({"bins": 3},)

    def __init__(self, bins: int = 3, rule: str = "best", tolerance: float = 0.0) -> None:
        if bins < 2:
            raise ValueError(f"--bins: must be at least 2, got {bins}")
        super().__init__(bins=bins, **({} if rule == "best" else {"rule": rule, "tolerance": tolerance}))
        self.bins, self.rule = bins, Rule(rule, tolerance)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> TableModel:
        classes = choose_classes(features, loss, self.bins)
        cls = classes.classify(features)
        return TableModel(classes, Profiles.learn(classes.count, cls, loss), self.rule,
                          self.rule.costs(classes.count, cls, cost))


@dataclass(frozen=True)
class ConstantModel(Model):
    arm: int

    def choose(self, features: np.ndarray) -> np.ndarray:
        return np.full(len(features), self.arm, dtype=np.int64)


class SingleBest(Learner):
    """The arm with the best mean training loss, whatever the instance (the SBS baseline)."""

    name = "sbs"
    summary = "the single best arm on the training instances"
    uses_features = False

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> ConstantModel:
        return ConstantModel(int(np.argmin(arm_means(loss))))
