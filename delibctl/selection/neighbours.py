"""k nearest neighbours: the arm that did best on the training instances most like this one.

The nearness of ISAC (Kadioglu et al., ECAI 2010) and SUNNY (Amadini, Gabbrielli & Mauro, TPLP
2014; made for MiniZinc scenarios such as CSP-Minizinc-Time-2016): features imputed, signed-log
(instance features span orders of magnitude) and standardised on the training instances;
Euclidean distance; the ``k`` nearest training instances vote with their losses, and the arm
with the lowest mean loss over the neighbours it was scored on is chosen. The mean is of the
loss itself (PAR10 for a runtime scenario), not of its log: over a handful of instances, the mean
PAR10 is the estimate of the score the selector is judged by, timeouts included.

Pure numpy: needs no extra. An arm none of the neighbours was scored on (the robot's samples
score one arm per cycle) is chosen only if no arm was; ties go to the better pooled mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delibctl.selection.forests import signed_log
from delibctl.selection.learner import Imputer, Learner, Model, arm_means, lowest, whole_at_least

# Distances are computed this many query rows at a time: (rows x training instances) floats.
CHUNK = 256


@dataclass(frozen=True)
class Standardiser:
    """Imputed, signed-log features scaled to mean 0 and spread 1 on the training instances (a
    feature constant there keeps spread 1: it adds nothing to any distance)."""

    imputer: Imputer
    centre: np.ndarray
    spread: np.ndarray

    @staticmethod
    def learn(features: np.ndarray) -> Standardiser:
        imputer = Imputer.learn(features)
        x = signed_log(imputer(features))
        spread = x.std(axis=0)
        return Standardiser(imputer, x.mean(axis=0), np.where(spread > 0, spread, 1.0))

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return (signed_log(self.imputer(features)) - self.centre) / self.spread


@dataclass(frozen=True)
class NeighboursModel(Model):
    standardiser: Standardiser
    points: np.ndarray  # the training instances, standardised
    loss: np.ndarray  # their loss (instances, arms), NaN where not scored
    k: int
    pooled: np.ndarray

    def nearest(self, features: np.ndarray) -> np.ndarray:
        """The indices of each row's ``k`` nearest training instances, nearest first (ties to
        the earlier instance, so a choice never depends on how a sort breaks them)."""
        z = self.standardiser(features)
        squares = (self.points ** 2).sum(axis=1)
        out = np.empty((len(z), min(self.k, len(self.points))), dtype=np.int64)
        for start in range(0, len(z), CHUNK):
            part = z[start:start + CHUNK]
            distance = squares[None, :] - 2.0 * part @ self.points.T + (part ** 2).sum(axis=1)[:, None]
            out[start:start + CHUNK] = np.argsort(distance, axis=1, kind="stable")[:, :out.shape[1]]
        return out

    def choose(self, features: np.ndarray) -> np.ndarray:
        near = self.loss[self.nearest(features)]  # (rows, k, arms)
        scored = np.isfinite(near)
        count = scored.sum(axis=1)
        total = np.where(scored, near, 0.0).sum(axis=1)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.inf)
        return lowest(mean, self.pooled)


class Neighbours(Learner):
    """k nearest neighbours (signed-log, standardised features; Euclidean): the arm with the
    lowest mean loss over the ``k`` most similar training instances."""

    name = "knn"
    summary = "k nearest training instances (standardised signed-log features); their best mean loss"
    grid = ({"k": 5}, {"k": 10}, {"k": 20}, {"k": 40})
    in_auto = False  # not among auto's and ensemble's candidates: docs/aslib.md, tenth round

    def __init__(self, k: int = 10) -> None:
        whole_at_least("k", k, 1)
        super().__init__(k=k)
        self.k = k

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> NeighboursModel:
        if len(loss) == 0:
            raise ValueError(f"{self.name}: no training instances")
        standardiser = Standardiser.learn(features)
        return NeighboursModel(standardiser, standardiser(features), np.asarray(loss, dtype=float), self.k,
                               arm_means(loss))
