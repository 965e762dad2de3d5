"""``ensemble``: the best learners of the inner cross-validation voting, not one alone.

``auto`` picks one candidate by its inner cross-validation loss; on a few hundred training
instances a few timeouts decide that pick, and the learners it passes over are often right
where it is wrong. ``ensemble`` keeps the same inner folds and candidates, ranks the learners
by their best setting's held-out loss, and lets the top k vote (each its best setting): the
arm most of them choose, a tie to the best-ranked member's arm, then to the better pooled
mean. k (1..``size``) is chosen on the same held-out choices, ties to the smaller k; k = 1 is
``auto``. One member per learner keeps the voters different (three settings of one svm would
vote as one), and a single k chosen from a nested family cannot fit the held-out rows as a
free combination would: Caruana et al.'s greedy ensemble selection, tried first, added a
different candidate for every few instances a step fixed on the 90 training instances of
CSP-Minizinc (docs/aslib.md). Nothing but the training instances decides the members.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delibctl.selection.crossval import INNER_TREES, Auto, AutoModel, Choice, InnerScores, mean_loss
from delibctl.selection.learner import Learner, Model, arm_means, held_out_loss, lowest
from delibctl.selection.presolve import Presolver, Schedules


def vote(choices: np.ndarray, weights: np.ndarray, arms: int, pooled: np.ndarray) -> np.ndarray:
    """Per row, the arm with the most weighted votes of ``choices`` (rows, members); a tie to
    the first member's arm, then to the lower ``pooled`` mean."""
    votes = np.zeros((len(choices), arms))
    rows = np.arange(len(choices))
    for member, weight in enumerate(weights):
        votes[rows, choices[:, member]] += weight
    votes[rows, choices[:, 0]] += 0.5  # weights are whole numbers: this only breaks ties
    return lowest(-votes, pooled)


def ranked_learners(inner: InnerScores, means: np.ndarray | None = None) -> list[int]:
    """The best setting of every learner (by name), best first (ties to the earlier candidate),
    by ``means`` (default: each candidate's mean held-out loss)."""
    means = inner.means() if means is None else means
    seen: set[str] = set()
    out: list[int] = []
    for c in sorted(range(len(inner.pool)), key=lambda c: (means[c], c)):
        if inner.pool[c].name not in seen:
            seen.add(inner.pool[c].name)
            out.append(c)
    return out


def select(inner: InnerScores, size: int) -> tuple[list[int], list[float]]:
    """The top k learners, k (1..size) with the lowest held-out loss of their vote (ties to the
    smaller k); and that loss for every k tried."""
    ranked = ranked_learners(inner)[:size]
    pooled = arm_means(inner.loss)
    arms = inner.loss.shape[1]
    tried = []
    for k in range(1, len(ranked) + 1):
        picks = vote(inner.chosen[:, ranked[:k]], np.ones(k), arms, pooled)
        tried.append(mean_loss(held_out_loss(inner.loss, picks)))
    k = int(np.argmin(tried)) + 1
    return ranked[:k], tried


@dataclass(frozen=True)
class VoteModel(Model):
    members: tuple[Model, ...]  # the first is the best single candidate
    weights: np.ndarray  # each member's multiplicity
    arms: int
    pooled: np.ndarray

    def choose(self, features: np.ndarray) -> np.ndarray:
        choices = np.column_stack([m.choose(features) for m in self.members])
        return vote(choices, self.weights, self.arms, self.pooled)


class Ensemble(Auto):
    """The top k learners of the inner cross-validation voting, k chosen there too."""

    name = "ensemble"
    summary = "the top k learners of auto's inner cross-validation vote (k chosen there)"

    def __init__(self, inner: int = 5, choices: tuple[Learner, ...] | None = None, refit_trees: int = 0,
                 repeats: int = 1, inner_trees: int = INNER_TREES, size: int = 5, joint: bool = False,
                 also: str = "") -> None:
        if size < 1:
            raise ValueError(f"ensemble size: must be at least 1, got {size}")
        super().__init__(inner, choices, refit_trees, repeats, inner_trees, joint=joint, also=also)
        self.params["size"], self.size = size, size

    def fit_scheduled(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None,
                      schedules: Schedules) -> tuple[Model, Presolver]:
        """``joint``: the voters, k and the pre-solver chosen together on the same held-out
        choices: the learners ranked by their best setting's loss with its best pre-solver ahead
        (or none), and for every k the vote's loss with the vote's best pre-solver; the lowest
        (k, pre-solver) taken, ties to the smaller k. Otherwise (the default) the vote is chosen
        as ``fit`` chooses it and the pre-solver searched against its held-out arms."""
        if not self.joint:
            return super().fit_scheduled(features, loss, seed, cost, schedules)  # auto's, which is Learner's
        inner = self.scored(features, loss, seed, cost)
        tiled = schedules.tiled(self.repeats)
        own = np.array([tiled.best(inner.loss, inner.chosen[:, c])[1] for c in range(len(inner.pool))])
        ranked = ranked_learners(inner, own)[:self.size]
        pooled = arm_means(inner.loss)
        tried = []
        for k in range(1, len(ranked) + 1):
            picks = vote(inner.chosen[:, ranked[:k]], np.ones(k), inner.loss.shape[1], pooled)
            tried.append((tiled.best(inner.loss, picks), picks))
        k = min(range(len(tried)), key=lambda i: (tried[i][0][1], i)) + 1
        (pre, _), picks = tried[k - 1]
        return self._voting(inner, ranked[:k], features, loss, seed, cost, picks, own), pre

    def _voting(self, inner: InnerScores, top: list[int], features: np.ndarray, loss: np.ndarray, seed: int,
                cost: np.ndarray | None, held: np.ndarray, means: np.ndarray) -> AutoModel:
        """The top learners refitted on all the rows, voting; ``held`` their vote's held-out arms."""
        members = tuple(self.refit(inner.pool[c], features, loss, seed, cost) for c in top)
        shown = " + ".join(inner.pool[c].name for c in top)
        scores = tuple((c.describe(), float(m)) for c, m in zip(inner.pool, means))
        return AutoModel(VoteModel(members, np.ones(len(top)), loss.shape[1], arm_means(loss)), Choice(shown, scores),
                         held)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> AutoModel:
        inner = self.scored(features, loss, seed, cost)
        top, _ = select(inner, self.size)
        held = vote(inner.chosen[:, top], np.ones(len(top)), loss.shape[1], arm_means(inner.loss))
        return self._voting(inner, top, features, loss, seed, cost, held, inner.means())
