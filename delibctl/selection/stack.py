"""``stack``: a soft ensemble of predicted costs, its members chosen inside the training data.

The candidates are ``auto``'s that predict every arm's loss (``LossLearner``: today the
``regression`` and ``linear`` settings of their grids). The same inner cross-validation as
``auto`` and ``ensemble`` (``Auto.inner_held_out``: the same inner folds, seeds and forest
sizes) gives every candidate's predictions on the inner rows its models were not fitted on.
Each candidate's predictions are taken to the loss's own units and then to one common scale,
the training loss's ``LossScale`` (log10(1 + PAR10) on runtimes spanning orders of magnitude,
the scale ``regression`` fits), and combined:

- ``combine=mean`` (default): the candidates ranked by the inner held-out loss of their own
  choices, the top k averaged; k (1..``size``) is the one whose averaged predictions' choices
  have the lowest inner held-out loss (ties to the smaller k), so k = 1 is ``auto`` over these
  candidates. The quantity chosen on is the one scored, the loss of the chosen arm, and a single
  k from a nested family cannot fit the inner rows the way free weights can.
- ``combine=nnls``: stacked regression (Wolpert 1992; Breiman, "Stacked regressions", 1996):
  non-negative least-squares weights for the candidates' inner held-out predictions against the
  scaled losses of every arm on every inner row, no intercept. It fits the regression, all arms
  alike, not the choice.

The members are then refitted on all the training instances. Nothing but the training
instances decides the members, k or the weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delibctl.selection.crossval import INNER_TREES, Auto, AutoModel, Choice, candidates, mean_loss
from delibctl.selection.learner import (
    Learner,
    LossLearner,
    LossScale,
    Model,
    PredictsLoss,
    arm_means,
    held_out_loss,
    lowest,
)

COMBINE = ("mean", "nnls")


@dataclass(frozen=True)
class StackModel(Model):
    members: tuple[PredictsLoss, ...]
    weights: np.ndarray
    scale: LossScale  # the common scale the members' predictions are averaged on
    pooled: np.ndarray

    def expected(self, features: np.ndarray) -> np.ndarray:
        """The weighted sum of the members' predicted losses, on the common scale."""
        return combined([self.scale.clipped(m.predicted_loss(features)) for m in self.members], self.weights)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(self.expected(features), self.pooled)


def combined(predictions: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """sum_c w_c p_c over the members with a positive weight (+inf where one of them is)."""
    out = np.zeros_like(predictions[0], dtype=float)
    for p, w in zip(predictions, weights):
        if w > 0:
            out = out + w * p
    return out


def top_k(predictions: np.ndarray, loss: np.ndarray, own: np.ndarray, size: int) -> tuple[np.ndarray, list[float]]:
    """``combine=mean``: equal weights for the top k candidates by ``own`` (their own choices'
    inner loss), k with the lowest inner loss of the averaged predictions' choices; and that
    loss for every k tried. ``predictions`` is (rows, candidates, arms)."""
    ranked = sorted(range(predictions.shape[1]), key=lambda c: (own[c], c))[:size]
    pooled = arm_means(loss)
    tried = []
    for k in range(1, len(ranked) + 1):
        picks = lowest(predictions[:, ranked[:k], :].mean(axis=1), pooled)
        tried.append(mean_loss(held_out_loss(loss, picks)))
    k = int(np.argmin(tried)) + 1
    weights = np.zeros(predictions.shape[1])
    weights[ranked[:k]] = 1.0 / k
    return weights, tried


def nnls_weights(predictions: np.ndarray, target: np.ndarray, own: np.ndarray) -> np.ndarray:
    """``combine=nnls``: the non-negative least-squares weights of the candidates' predictions
    for the scaled loss, over every (row, arm) where all are known; the best candidate alone
    when no weight is positive."""
    from scipy.optimize import nnls

    known = np.isfinite(target) & np.isfinite(predictions).all(axis=1)
    weights = np.zeros(predictions.shape[1])
    if known.any():
        design = np.stack([predictions[:, c, :][known] for c in range(predictions.shape[1])], axis=1)
        weights = nnls(design, target[known])[0]
    if not (weights > 0).any():
        weights[int(np.argmin(own))] = 1.0
    return weights


class Stack(Auto):
    """The regressors among auto's candidates, their predicted losses averaged (top k, k chosen
    by the inner cross-validation) or stacked (non-negative least squares)."""

    name = "stack"
    summary = "the best of auto's regressors, their predicted losses averaged (k chosen inside the training data)"
    extra = "learn"

    def __init__(self, inner: int = 5, choices: tuple[Learner, ...] | None = None, refit_trees: int = 0,
                 repeats: int = 1, inner_trees: int = INNER_TREES, size: int = 6, combine: str = "mean") -> None:
        if size < 1:
            raise ValueError(f"stack size: must be at least 1, got {size}")
        if combine not in COMBINE:
            raise ValueError(f"combine: unknown {combine!r} ({', '.join(COMBINE)})")
        super().__init__(inner, choices, refit_trees, repeats, inner_trees)
        self.size, self.combine = size, combine
        self.params.update(size=size, **({"combine": combine} if combine != "mean" else {}))

    def pool(self) -> tuple[Learner, ...]:
        given = self.choices if self.choices is not None else tuple(candidates())
        pool = tuple(c for c in given if isinstance(c, LossLearner))
        if not pool:
            raise ValueError("stack: none of its candidates predicts every arm's loss")
        return pool

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> AutoModel:
        pool, scale = self.pool(), LossScale.learn(loss)

        def predict(model: Any, x: np.ndarray) -> np.ndarray:  # its choices, then its predictions
            return np.column_stack([model.choose(x), scale.clipped(model.predicted_loss(x))])

        held = self.inner_held_out(pool, features, loss, seed, cost, predict)
        inner_loss = np.tile(loss, (self.repeats, 1))
        own = np.array([mean_loss(held_out_loss(inner_loss, h[:, 0].astype(np.int64))) for h in held])
        predictions = np.stack([h[:, 1:] for h in held], axis=1)  # (rows, candidates, arms)
        if self.combine == "mean":
            weights, _ = top_k(predictions, inner_loss, own, self.size)
        else:
            weights = nnls_weights(predictions, scale(inner_loss), own)
        used = [c for c in range(len(pool)) if weights[c] > 0]
        members = tuple(self.refit(pool[c], features, loss, seed, cost) for c in used)
        shown = " + ".join(f"{pool[c].describe()}" + ("" if self.combine == "mean" else f" x{weights[c]:.3g}")
                           for c in used)
        scores = tuple((c.describe(), float(m)) for c, m in zip(pool, own))
        model = StackModel(members, weights[used], scale, arm_means(loss))  # type: ignore[arg-type]
        # the combination's own inner held-out arms on the training rows (every split)
        arms = lowest(combined(list(predictions.transpose(1, 0, 2)), weights), arm_means(inner_loss))
        return AutoModel(model, Choice(shown, scores), arms)
