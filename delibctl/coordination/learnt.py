"""The learnt-classes coordinator (issue 29): the problem classes learnt from experiment 1's
samples instead of the hand-made bins, the paper's profile table and rule inside each.

The selection core's learned partition (:class:`delibctl.selection.partition.Partition`, a
regression tree over the percept's raw features grown to predict every arm's error at once)
is fitted on the training samples: one row per training cycle, its features the percept's raw
measurements (``Sample.features``), one column per arm holding the evaluation measure's error
(the measure the profiles learn: with the plan measure, how far the goalie doing what the arm
made it do, delay included, misses the ball), NaN for an arm that cycle did not score (a
training run scores its own process's budgets). Each leaf is a class; its profile table is
each arm's mean training error in the leaf (an arm scored fewer than ``learning.min_count``
times there takes its pooled mean, as the coordinator's table does) and the coordinator's rule
(``--rule``, tolerance by default) picks the leaf's arm once, when fitted.

Per cycle the tree is walked in plain Python from its arrays (a few microseconds: a
scikit-learn ``predict`` per cycle would cost a millisecond), so a learnt batch runs as fast
as a coordinated one. Fitting happens once per evaluate batch, in the process that runs it,
from the store (experiments.learnt); the fitted :class:`LearntClasses` travels to the workers
with the run's plan. The arrival feature's "never" (inf) is taken as :data:`NEVER` seconds, later
than any trial, so a split can separate it; a feature not recorded is the training median.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delibctl.coordination import rules
from delibctl.coordination.profiles import Arm
from delibctl.coordination.rules import SelectionRule
from delibctl.coordination.selectors import Choice, Selector, SelectorContext

NEVER = 1.0e6  # s: the arrival feature's inf (never in reach), beyond every trial's end
PARAMS = ("classes", "min_samples_leaf")


@dataclass(frozen=True, slots=True)
class LearntClasses:
    """A fitted partition as plain arrays: the tree (sklearn's node arrays), each leaf's arm,
    the training medians that fill a missing feature. ``classify``/``arm`` are per cycle."""

    left: tuple[int, ...]
    right: tuple[int, ...]
    feature: tuple[int, ...]
    threshold: tuple[float, ...]
    leaf_class: tuple[int, ...]  # node -> class index (-1: inner node)
    fill: tuple[float, ...]
    choices: tuple[Arm, ...]  # class -> the arm the rule picks from its profile table
    sources: tuple[str, ...]  # class -> "class" (its own Q decided) or "pooled"
    rows: int  # training cycles it was fitted on

    @property
    def classes(self) -> int:
        return len(self.choices)

    def classify(self, features: Sequence[float]) -> int:
        node = 0
        left, right, feature, threshold = self.left, self.right, self.feature, self.threshold
        while left[node] != -1:
            f = feature[node]
            x = features[f] if f < len(features) else math.nan
            if math.isnan(x):  # not recorded
                x = self.fill[f]
            elif x == math.inf:
                x = NEVER
            node = left[node] if x <= threshold[node] else right[node]
        return self.leaf_class[node]


def training_matrix(samples: np.ndarray, arms: Sequence[Arm]) -> tuple[np.ndarray, np.ndarray]:
    """(features, loss) of training samples (``samples_for_runs(..., features=True)``): a row
    per (run, trial, cycle) with features, a column per arm (NaN: not scored that cycle)."""
    col = {a: i for i, a in enumerate(arms)}
    rows: dict[tuple[int, int, int], int] = {}
    feats: list[tuple[float, ...]] = []
    cells: list[tuple[int, int, float]] = []
    for s in samples:
        f = s["features"]
        arm = (str(s["process"]), float(s["budget_ms"]))
        if f is None or arm not in col:
            continue
        key = (int(s["run_id"]), int(s["trial_index"]), int(s["cycle"]))
        r = rows.get(key)
        if r is None:
            r = rows[key] = len(feats)
            feats.append(f)
        cells.append((r, col[arm], float(s["error"])))
    width = max((len(f) for f in feats), default=0)
    x = np.full((len(feats), width), np.nan)
    for i, f in enumerate(feats):
        x[i, : len(f)] = f
    x[np.isposinf(x)] = NEVER
    loss = np.full((len(feats), len(arms)), np.nan)
    for r, c, e in cells:
        loss[r, c] = e
    return x, loss


def leaf_size(rows: int, params: Mapping[str, str], classes: int) -> int:
    """The tree's ``min_samples_leaf``: given, or enough rows per leaf that there are at most
    ``classes`` leaves (by default as many as the hand-made layout has classes)."""
    if "min_samples_leaf" in params:
        return max(1, int(params["min_samples_leaf"]))
    most = int(params.get("classes", classes))
    return max(1, math.ceil(rows / max(most, 1)))


def fit_classes(samples: np.ndarray, arms: Sequence[Arm], rule: SelectionRule, *, classes: int,
                min_count: int, params: Mapping[str, str], seed: int) -> LearntClasses:
    """The learnt partition of the training ``samples`` and each class's arm under ``rule``.
    ValueError (one line) without scikit-learn or without samples that have features."""
    from delibctl.selection.learner import need_sklearn
    from delibctl.selection.partition import Partition

    need_sklearn("learnt")
    x, loss = training_matrix(samples, arms)
    if not len(x):
        raise ValueError("--selector learnt: the profile set's training runs have no samples with features "
                         "(stored before revision 0010?): train again with this delibctl")
    model = Partition(min_samples_leaf=leaf_size(len(x), params, classes)).fit(x, loss, seed)
    tree = model.tree.tree_
    leaf = model.classify(x)
    choices, sources = _leaf_choices(leaf, loss, arms, rule, model.classes, min_count)
    return LearntClasses(
        tuple(int(v) for v in tree.children_left), tuple(int(v) for v in tree.children_right),
        tuple(int(v) for v in tree.feature), tuple(float(v) for v in tree.threshold),
        tuple(int(v) for v in model.leaf_of_node), tuple(float(v) for v in model.imputer.fill),
        choices, sources, len(x))


def _leaf_choices(leaf: np.ndarray, loss: np.ndarray, arms: Sequence[Arm], rule: SelectionRule, classes: int,
                  min_count: int) -> tuple[tuple[Arm, ...], tuple[str, ...]]:
    """Each class's arm: the rule over its profile table (own mean with ``min_count`` samples,
    else the pooled mean; an arm never scored is left out, as the coordinator's table does)."""
    scored = np.isfinite(loss)
    sums = np.zeros((classes, len(arms)))
    n = np.zeros((classes, len(arms)))
    np.add.at(sums, leaf, np.where(scored, loss, 0.0))
    np.add.at(n, leaf, scored.astype(float))
    total, count = sums.sum(axis=0), n.sum(axis=0)
    apply = rules.RULES.get(rule.name, rules.tolerance_rule)
    choices: list[Arm] = []
    sources: list[str] = []
    for c in range(classes):
        table: dict[Arm, float] = {}
        source: dict[Arm, str] = {}
        for j, arm in enumerate(arms):
            if n[c, j] >= min_count:
                table[arm], source[arm] = sums[c, j] / n[c, j], "class"
            elif count[j]:
                table[arm], source[arm] = total[j] / count[j], "pooled"
        pick = apply(table, rule)
        choices.append(pick)
        sources.append(source[pick])
    return tuple(choices), tuple(sources)


class LearntCoordinator(Selector):
    """The coordinator over learnt classes: a class per leaf of a tree over the raw features.

    ``--param classes=N`` (at most N classes; default the layout's count) or
    ``--param min_samples_leaf=N``. Its batch is fitted from the training runs of its profile
    set (``reads_samples``), once, when the batch starts."""

    name = "learnt"
    reads_profiles = True  # its batch names the profile set whose training runs it learns from
    reads_samples = True
    takes_params = True

    @classmethod
    def check_params(cls, name: str, params: Mapping[str, str]) -> None:
        for key, value in params.items():
            if key not in PARAMS:
                raise ValueError(f"--param: {name} has no parameter {key!r} (it has {', '.join(PARAMS)})")
            if not value.isdigit() or int(value) < 1:
                raise ValueError(f"--param {key}: a whole number of at least 1, got {value!r}")

    @classmethod
    def fit(cls, samples: np.ndarray, context: SelectorContext, *, classes: int, seed: int) -> LearntClasses:
        min_count = context.learning.min_count if context.learning else 1
        return fit_classes(samples, context.arms, context.rule, classes=classes, min_count=min_count,
                           params=dict(context.params), seed=seed)

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        if not isinstance(context.fitted, LearntClasses):
            raise ValueError("--selector learnt: not fitted (its batch fits it from the training samples)")
        return cls(context.fitted)

    def __init__(self, fitted: LearntClasses) -> None:
        self.fitted = fitted
        self._choices = [Choice(d, t, f"learnt-{s}") for (d, t), s in zip(fitted.choices, fitted.sources)]

    def choose_for(self, features: Sequence[float]) -> Choice:
        return self._choices[self.fitted.classify(features)]

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        raise NotImplementedError("the learnt coordinator chooses from the percept's features, not its class")

    def deliberate(self, cycle: Any) -> tuple[Choice, Any, list[Any]]:
        done: tuple[Choice, Any, list[Any]] = cycle.run(self.choose_for(cycle.features))
        return done
