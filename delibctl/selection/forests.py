"""Two learners from the algorithm-selection literature, on scikit-learn's random forests.

- ``regression``: one forest per arm predicts the arm's (log) loss from the features; the arm
  with the best prediction is chosen (LLAMA's ``regr.randomForest``, AutoFolio's regression).
- ``pairwise``: one cost-sensitive classifier per pair of arms says which of the two is
  better, each training instance weighted by what the wrong choice would cost (|loss_i -
  loss_j|, SATzilla 2012's pairwise voting); every pair votes with its predicted probability,
  the arm with the most votes is chosen.

scikit-learn is the optional extra ``learn``: imported only when a model is fitted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delibctl.selection.learner import Imputer, Learner, LossScale, Model, arm_means, lowest, need_sklearn


@dataclass(frozen=True)
class RegressionModel(Model):
    imputer: Imputer
    forests: tuple[Any, ...]  # one joint forest, or one per arm (None: never scored, never chosen)
    pooled: np.ndarray

    def expected(self, features: np.ndarray) -> np.ndarray:
        """Predicted (scaled) loss of every arm per row; +inf for an arm never scored."""
        x = self.imputer(features)
        if len(self.forests) == 1 and len(self.pooled) > 1:  # the joint forest
            return np.asarray(self.forests[0].predict(x)).reshape(len(x), -1)
        cols = [np.full(len(x), np.inf) if f is None else f.predict(x) for f in self.forests]
        return np.column_stack(cols)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(self.expected(features), self.pooled)


class Regression(Learner):
    """Per-arm random-forest regression of the (log) loss."""

    name = "regression"
    extra = "learn"
    grid = ({"max_features": 0.5}, {"max_features": 1.0})

    def __init__(self, trees: int = 100, max_features: float = 0.5, min_samples_leaf: int = 1,
                 joint: bool = True, **params: Any) -> None:
        super().__init__(trees=trees, max_features=max_features, min_samples_leaf=min_samples_leaf, **params)
        self.trees, self.max_features, self.min_samples_leaf = trees, max_features, min_samples_leaf
        self.joint = joint

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int) -> RegressionModel:
        need_sklearn(self.name)
        from sklearn.ensemble import RandomForestRegressor

        imputer = Imputer.learn(features)
        x, scale = imputer(features), LossScale.learn(loss)
        target = scale(loss)
        if self.joint and np.isfinite(target).all():
            # Every arm scored on every instance: one forest predicts all arms at once, its
            # splits chosen for what separates the arms (faster, and better on small scenarios).
            forest = RandomForestRegressor(n_estimators=self.trees, max_features=self.max_features,
                                           min_samples_leaf=self.min_samples_leaf, random_state=seed, n_jobs=1)
            return RegressionModel(imputer, (forest.fit(x, target),), arm_means(loss))
        forests: list[Any] = []
        for arm in range(loss.shape[1]):
            rows = np.isfinite(target[:, arm])
            if not rows.any():
                forests.append(None)
                continue
            forest = RandomForestRegressor(n_estimators=self.trees, max_features=self.max_features,
                                           min_samples_leaf=self.min_samples_leaf, random_state=seed + arm, n_jobs=1)
            forests.append(forest.fit(x[rows], target[rows, arm]))
        return RegressionModel(imputer, tuple(forests), arm_means(loss))


@dataclass(frozen=True)
class PairwiseModel(Model):
    imputer: Imputer
    arms: int
    # (i, j, classifier or None, constant vote for i when the pair never disagreed)
    pairs: tuple[tuple[int, int, Any, float], ...]
    pooled: np.ndarray

    def votes(self, features: np.ndarray) -> np.ndarray:
        x = self.imputer(features)
        votes = np.zeros((len(x), self.arms))
        for i, j, clf, constant in self.pairs:
            if clf is None:
                p = np.full(len(x), constant)
            else:
                p = clf.predict_proba(x)[:, list(clf.classes_).index(1)]
            votes[:, i] += p
            votes[:, j] += 1.0 - p
        return votes

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(-self.votes(features), self.pooled)


class Pairwise(Learner):
    """Pairwise cost-sensitive random-forest classification, each pair voting."""

    name = "pairwise"
    extra = "learn"
    grid = ({"max_features": 0.5},)

    def __init__(self, trees: int = 50, max_features: float = 0.5, **params: Any) -> None:
        super().__init__(trees=trees, max_features=max_features, **params)
        self.trees, self.max_features = trees, max_features

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int) -> PairwiseModel:
        need_sklearn(self.name)
        from sklearn.ensemble import RandomForestClassifier

        imputer = Imputer.learn(features)
        x = imputer(features)
        pairs: list[tuple[int, int, Any, float]] = []
        arms = loss.shape[1]
        for i in range(arms):
            for j in range(i + 1, arms):
                both = np.isfinite(loss[:, i]) & np.isfinite(loss[:, j])
                weight = np.abs(loss[both, i] - loss[both, j])
                label = (loss[both, i] < loss[both, j]).astype(int)  # 1: i is the better one
                matters = weight > 0
                if not matters.any():  # never scored together, or always equal: no vote either way
                    pairs.append((i, j, None, 0.5))
                    continue
                if len(np.unique(label[matters])) < 2:
                    pairs.append((i, j, None, float(label[matters][0])))
                    continue
                clf = RandomForestClassifier(n_estimators=self.trees, max_features=self.max_features,
                                             random_state=seed + i * arms + j, n_jobs=1)
                clf.fit(x[both][matters], label[matters], sample_weight=weight[matters])
                pairs.append((i, j, clf, 0.0))
        return PairwiseModel(imputer, arms, tuple(pairs), arm_means(loss))
