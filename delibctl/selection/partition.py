"""A learned partition: the problem classes learnt from the features instead of fixed.

A regression tree over the features, grown to predict every arm's (log) loss at once, so each
split separates instances on which the arms do differently; its leaves are the problem classes.
Inside each leaf sits the paper's profile table, Q(class, arm) the mean training loss of the
arm on the leaf's instances, and the paper's selection rule chooses from it (``best``, or
``tolerance`` with a cost), with the pooled fallback where a leaf never saw an arm. It is the
72 hand-made classes of the goalie made by the data. ``min_samples_leaf`` keeps every class
learnable from several instances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delibctl.selection.classes import Profiles, Rule
from delibctl.selection.learner import Imputer, Learner, LossScale, Model, need_sklearn, whole_at_least


@dataclass(frozen=True)
class PartitionModel(Model):
    imputer: Imputer
    tree: Any
    leaf_of_node: np.ndarray  # tree node id -> class index (-1 for inner nodes)
    profiles: Profiles
    rule: Rule
    costs: Profiles | None

    @property
    def classes(self) -> int:
        return len(self.profiles.means)

    def classify(self, features: np.ndarray) -> np.ndarray:
        """Each row's learnt problem class (0..classes-1)."""
        return self.leaf_of_node[self.tree.apply(self.imputer(features))]

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.rule.apply(self.profiles, self.classify(features), self.costs)


class Partition(Learner):
    """A regression tree whose leaves are problem classes, each holding a profile table."""

    name = "partition"
    summary = "a tree whose leaves are learnt classes, each with a profile table"
    extra = "learn"
    grid = ({"min_samples_leaf": 10}, {"min_samples_leaf": 20})

    def __init__(self, min_samples_leaf: int = 10, rule: str = "best", tolerance: float = 0.0) -> None:
        whole_at_least("min_samples_leaf", min_samples_leaf, 1)
        super().__init__(min_samples_leaf=min_samples_leaf,
                         **({} if rule == "best" else {"rule": rule, "tolerance": tolerance}))
        self.min_samples_leaf, self.rule = min_samples_leaf, Rule(rule, tolerance)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> PartitionModel:
        need_sklearn(self.name)
        from sklearn.tree import DecisionTreeRegressor

        imputer = Imputer.learn(features)
        scale = LossScale.learn(loss)
        target = scale(loss)
        # An arm not scored on an instance is taken at its mean over the instances it was
        # scored on, for growing the tree only; the leaves' tables use scored losses alone.
        col_means = np.nanmean(np.where(np.isfinite(target), target, np.nan), axis=0) if np.isfinite(target).any() else None
        if col_means is not None:
            target = np.where(np.isfinite(target), target, np.nan_to_num(col_means)[None, :])
        tree = DecisionTreeRegressor(min_samples_leaf=self.min_samples_leaf, random_state=seed)
        tree.fit(imputer(features), target)
        leaves = np.flatnonzero(tree.tree_.children_left == -1)
        leaf_of_node = np.full(tree.tree_.node_count, -1, dtype=np.int64)
        leaf_of_node[leaves] = np.arange(len(leaves))
        cls = leaf_of_node[tree.apply(imputer(features))]
        return PartitionModel(imputer, tree, leaf_of_node, Profiles.learn(len(leaves), cls, loss), self.rule,
                              self.rule.costs(len(leaves), cls, cost))
