"""``pairregr``: pairwise regression (LLAMA's ``regrPairs``; Kotthoff, "LLAMA", 2013).

For every pair of arms (i, j) a forest regresses the difference of their scaled losses,
t_i - t_j (``LossScale``, as ``regression`` fits: log10(1 + PAR10) on runtimes spanning orders
of magnitude), on the instances where both were scored. An arm's score on an instance is the
sum over its pairs of the predicted amount by which it beats the other, sum_j (t_j - t_i)
predicted; the arm with the highest score is chosen (ties to the better pooled mean).

Where every arm was scored on every training instance (every ASlib scenario), ``joint`` (the
default) fits one multi-output forest instead. A multi-output regression tree's split
criterion is the sum of its outputs' variances, and over the k(k-1)/2 differences

    sum_{i<j} var(t_i - t_j) = k * sum_i var(c_i),   c_i = t_i - mean_a t_a  (row-centred),

so a forest of the k row-centred losses grows the trees a forest of all k(k-1)/2 differences
grows (the criterion k times smaller, the same argmax), and a leaf's predicted difference is
the difference of its centred means: the scores are the same, from k outputs instead of
k(k-1)/2 (105 on SAT11-HAND). Centring removes what all arms share, an instance's hardness,
so the splits separate the arms rather than easy from hard instances (what the joint
``regression`` forest splits on). ``joint=false`` fits one forest per pair, LLAMA's
construction, each pair with its own splits (and the only way when the training instances
score only some arms, as the robot's do).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Any, ClassVar

import numpy as np

from delibctl.selection.classes import ConstantModel
from delibctl.selection.forests import MAX_FEATURES_NAMES, forest_class, forest_class_name, max_features_of
from delibctl.selection.learner import (
    Imputer,
    Learner,
    LossScale,
    Model,
    arm_means,
    lowest,
    need_sklearn,
    whole_at_least,
)


@dataclass(frozen=True)
class PairRegressionModel(Model):
    imputer: Imputer
    arms: int
    joint: Any  # the forest of every arm's row-centred scaled loss, or None
    pairs: tuple[tuple[int, int, Any], ...]  # (i, j, forest of t_i - t_j), where not joint
    scored: np.ndarray  # per arm: scored on some training instance
    pooled: np.ndarray

    def scores(self, features: np.ndarray) -> np.ndarray:
        """Per row, each arm's sum over its pairs of the predicted amount (in scaled loss) by
        which it beats the other arm; -inf for an arm never scored."""
        x = self.imputer(features)
        if self.joint is not None:
            centred = np.asarray(self.joint.predict(x)).reshape(len(x), -1)
            score = centred.sum(axis=1, keepdims=True) - self.arms * centred  # sum_j (c_j - c_i)
        else:
            score = np.zeros((len(x), self.arms))
            for i, j, forest in self.pairs:
                difference = forest.predict(x)  # t_i - t_j: positive when j is the better
                score[:, i] -= difference
                score[:, j] += difference
        return np.where(self.scored[None, :], score, -np.inf)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(-self.scores(features), self.pooled)


class PairRegression(Learner):
    """Pairwise regression of the arms' loss differences, the arm that beats the others by most.

    Defaults from R's randomForest for regression, what LLAMA's ``regrPairs`` runs: Breiman's
    forest, a third of the features per split, nodes of ``nodesize`` (5) or fewer instances not
    split; 100 trees (the project's forests' size; R's 500 only lowers the variance)."""

    name = "pairregr"
    summary = "a forest of every pair of arms' loss difference; the arm that beats the others by most"
    extra = "learn"
    in_auto = False  # not among auto's candidates: their pool (and its measured figures) stays as it is

    named_values: ClassVar[dict[str, tuple[str, ...]]] = {"max_features": MAX_FEATURES_NAMES}

    def __init__(self, trees: int = 100, max_features: float | str = 0.333, nodesize: int = 5,
                 joint: bool = True, forest: str = "random") -> None:
        whole_at_least("trees", trees, 1)
        whole_at_least("nodesize", nodesize, 1)
        max_features = max_features_of(max_features)
        forest_class_name(forest)
        super().__init__(trees=trees, max_features=max_features, nodesize=nodesize, forest=forest,
                         **({} if joint else {"joint": False}))
        self.trees, self.max_features, self.nodesize = trees, max_features, nodesize
        self.joint, self.forest = joint, forest

    def _forest(self, seed: int) -> Any:
        Forest = forest_class(self.forest, "regression")
        return Forest(n_estimators=self.trees, max_features=self.max_features, min_samples_split=self.nodesize + 1,
                      random_state=seed, n_jobs=1)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        need_sklearn(self.name)
        arms = loss.shape[1]
        if arms < 2:
            return ConstantModel(0)
        imputer = Imputer.learn(features)
        x, target = imputer(features), LossScale.learn(loss)(loss)
        scored, pooled = np.isfinite(target).any(axis=0), arm_means(loss)
        if self.joint and np.isfinite(target).all():
            centred = target - target.mean(axis=1, keepdims=True)
            return PairRegressionModel(imputer, arms, self._forest(seed).fit(x, centred), (), scored, pooled)
        pairs: list[tuple[int, int, Any]] = []
        for n, (i, j) in enumerate(combinations(range(arms), 2)):
            both = np.isfinite(target[:, i]) & np.isfinite(target[:, j])
            if both.any():  # never scored together: the pair says nothing
                pairs.append((i, j, self._forest(seed + n).fit(x[both], target[both, i] - target[both, j])))
        return PairRegressionModel(imputer, arms, None, tuple(pairs), scored, pooled)

