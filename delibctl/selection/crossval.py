"""Cross-validation inside the training data: folds, and ``auto``, a learner that chooses.

``auto`` splits its training instances into inner folds, scores every registered learner and
every setting in its ``grid`` on them (mean loss of the arm each chose on the held-out inner
fold), and refits the best on all its training instances. It never sees anything but what it
was given to fit, so under an outer cross-validation the test fold plays no part in the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delibctl.seeding import rng
from delibctl.selection.learner import Learner, Model


def kfold(n: int, k: int, seed: int) -> np.ndarray:
    """A fold (0..k-1) for each of ``n`` instances: a seeded shuffle dealt round robin."""
    folds = np.empty(n, dtype=np.int64)
    folds[rng(seed, n, k).permutation(n)] = np.arange(n) % k
    return folds


def held_out_loss(loss: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """The loss of the chosen arm per row (NaN where that arm was not scored)."""
    return loss[np.arange(len(loss)), chosen]


def cross_validate(learner: Learner, features: np.ndarray, loss: np.ndarray, folds: np.ndarray,
                   seed: int, cost: np.ndarray | None = None) -> np.ndarray:
    """Each instance's loss under a model fitted without its fold."""
    out = np.full(len(loss), np.nan)
    for fold in np.unique(folds):
        test = folds == fold
        model = learner.fit(features[~test], loss[~test], seed, None if cost is None else cost[~test])
        out[test] = held_out_loss(loss[test], model.choose(features[test]))
    return out


@dataclass(frozen=True)
class Choice:
    """What ``auto`` chose, and the inner-CV mean loss of every candidate (the record)."""

    chosen: str
    scores: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class AutoModel(Model):
    model: Model
    choice: Choice = field(repr=False)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.model.choose(features)


def candidates(exclude: tuple[str, ...] = ("auto",)) -> list[Learner]:
    """Every registered learner (its extra installed) in every setting of its grid."""
    from delibctl.registry import LEARNERS

    out: list[Learner] = []
    for name in LEARNERS.names():
        if name in exclude:
            continue
        cls = LEARNERS.load(name)
        if not cls.in_auto:
            continue
        if cls.extra == "learn":
            try:
                import sklearn  # noqa: F401
            except ImportError:
                continue
        out.extend(cls(**params) for params in cls.grid)
    return out


class Auto(Learner):
    """The learner, and setting, with the best inner cross-validation score."""

    name = "auto"
    summary = "the learner chosen by cross-validation inside the training data"

    def __init__(self, inner: int = 5, choices: tuple[Learner, ...] | None = None, refit_trees: int = 300,
                 repeats: int = 1) -> None:
        if inner < 2:
            raise ValueError(f"inner folds: must be at least 2, got {inner}")
        if repeats < 1:
            raise ValueError(f"inner repeats: must be at least 1, got {repeats}")
        super().__init__(inner=inner, **({"repeats": repeats} if repeats > 1 else {}))
        self.inner, self.choices, self.refit_trees, self.repeats = inner, choices, refit_trees, repeats

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> AutoModel:
        pool = list(self.choices) if self.choices is not None else candidates()
        # Each repeat splits the instances anew: the choice then rests less on one split.
        splits = [kfold(len(loss), min(self.inner, len(loss)), seed + r) for r in range(self.repeats)]
        scored: list[tuple[float, int, Learner]] = []
        for order, learner in enumerate(pool):
            held = [np.nanmean(cross_validate(learner, features, loss, f, seed + r, cost)) for r, f in enumerate(splits)]
            scored.append((float(np.mean(held)), order, learner))
        best = min(scored, key=lambda s: (s[0], s[1]))[2]  # ties to the earlier (simpler) candidate
        choice = Choice(best.describe(), tuple((learner.describe(), score) for score, _, learner in scored))
        # A forest is cross-validated at its own size and refitted larger: more trees lower its
        # variance and change nothing else, and the inner folds stay affordable.
        if "trees" in best.params and self.refit_trees > int(best.params["trees"]):
            best = type(best)(**{**best.params, "trees": self.refit_trees})
        return AutoModel(best.fit(features, loss, seed, cost), choice)
