"""Cross-validation inside the training data: ``auto``, a learner that chooses (the folds and
held-out choices it uses are :mod:`.learner`'s).

``auto`` splits its training instances into inner folds, scores every registered learner and
every setting in its ``grid`` on them (mean loss of the arm each chose on the held-out inner
fold), and refits the best on all its training instances. It never sees anything but what it
was given to fit, so under an outer cross-validation the test fold plays no part in the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from delibctl.selection.learner import (
    Learner,
    Model,
    Predict,
    arms_chosen,
    held_out,
    held_out_loss,
    inner_folds,
    whole_at_least,
)
from delibctl.selection.presolve import Presolver, Schedules


@dataclass(frozen=True)
class Choice:
    """What ``auto`` chose, and the inner-CV mean loss of every candidate (the record)."""

    chosen: str
    scores: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class AutoModel(Model):
    """The chosen model, what was chosen, and the chosen configuration's held-out arms on the
    training rows it was chosen on (its inner cross-validation's, every repeated split one after
    the other): what a pre-solving schedule is searched against without a further cross-validation."""

    model: Model
    choice: Choice = field(repr=False)
    held_out: np.ndarray | None = field(default=None, repr=False)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.model.choose(features)


def candidates(exclude: tuple[str, ...] = ()) -> list[Learner]:
    """Every registered learner (its extra installed, ``in_auto``) in every setting of its grid,
    in the registry's order."""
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


def also_named(text: str) -> tuple[str, ...]:
    """``also``'s learners (comma-separated names): registered learners that are not among the
    candidates already (``in_auto`` False) and are not themselves choosers of candidates."""
    from delibctl.registry import LEARNERS

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    for name in names:
        cls = LEARNERS.load(LEARNERS.check(name, "also"))
        if cls.in_auto or issubclass(cls, Auto):
            raise ValueError(f"also: {name!r} is not a learner auto leaves out (it is a candidate already, "
                             "or it chooses among candidates)")
    if len(set(names)) < len(names):
        raise ValueError(f"also: a learner named twice in {text!r}")
    return names


def resized(learner: Learner, trees: int) -> Learner:
    """The learner with ``trees`` trees where it is a forest (``trees`` in its settings) and
    ``trees`` > 0; the learner itself otherwise."""
    if trees <= 0 or "trees" not in learner.params or int(learner.params["trees"]) == trees:
        return learner
    return type(learner)(**{**learner.params, "trees": trees})


@dataclass(frozen=True)
class InnerScores:
    """Every candidate's held-out choices on the inner folds: ``chosen`` (rows, candidates), an
    arm per instance and repeat, and ``loss`` (rows, arms) the matching losses."""

    pool: tuple[Learner, ...]
    chosen: np.ndarray
    loss: np.ndarray

    def means(self) -> np.ndarray:
        """Each candidate's mean held-out loss (+inf where none of its choices was scored)."""
        means = [mean_loss(held_out_loss(self.loss, self.chosen[:, c])) for c in range(len(self.pool))]
        return np.array(means)

    def within_one_se(self) -> int:
        """The earliest candidate (the simpler, in the registry's order) whose mean held-out loss
        is within one standard error of the best's: the standard error of its paired difference
        from the best, row by row (Breiman et al.'s one-standard-error rule, 1984). With a few
        hundred training rows and a few timeouts deciding the best, a difference smaller than
        that is the inner split's noise."""
        means = self.means()
        best = int(np.argmin(means))
        mine = held_out_loss(self.loss, self.chosen[:, best])
        for c in range(len(self.pool)):
            diff = held_out_loss(self.loss, self.chosen[:, c]) - mine
            diff = diff[np.isfinite(diff)]
            if c == best or (diff.size > 1 and means[c] <= means[best] + diff.std(ddof=1) / np.sqrt(diff.size)):
                return c
        return best


def mean_loss(held: np.ndarray) -> float:
    """The mean of the scored losses (+inf when none was scored: never the better one)."""
    scored = held[np.isfinite(held)]
    return float(scored.mean()) if scored.size else float("inf")


PICKS = ("best", "1se")  # auto's pick: the lowest inner loss, or the one-standard-error rule


# Trees of a forest cross-validated inside the training data (refitted at its grid's size):
# fewer than the refit's, for the speed target (docs/aslib.md, "Second round").
INNER_TREES = 25


class Auto(Learner):
    """The learner, and setting, with the best inner cross-validation score.

    Forests are cross-validated with ``inner_trees`` trees (0: as in their grid) and the chosen
    one refitted with ``refit_trees`` (0: as in its grid): a forest's trees lower its variance
    and change nothing else, so fewer make the inner folds cheaper and rank the candidates
    nearly as a full forest would. ``pick``: ``best`` (the lowest inner loss) or ``1se`` (the
    earliest candidate within one standard error of it, ``InnerScores.within_one_se``)."""

    name = "auto"
    summary = "the learner chosen by cross-validation inside the training data"
    in_auto = False  # not its own candidate

    def __init__(self, inner: int = 5, choices: tuple[Learner, ...] | None = None, refit_trees: int = 0,
                 repeats: int = 1, inner_trees: int = INNER_TREES, pick: str = "best", joint: bool = False,
                 also: str = "") -> None:
        if pick not in PICKS:
            raise ValueError(f"pick: unknown {pick!r} ({', '.join(PICKS)})")
        if inner < 2:
            raise ValueError(f"inner folds: must be at least 2, got {inner}")
        if repeats < 1:
            raise ValueError(f"inner repeats: must be at least 1, got {repeats}")
        whole_at_least("inner_trees", inner_trees, 0)
        whole_at_least("refit_trees", refit_trees, 0)
        # Every setting away from its default is named, so a result says what made it.
        super().__init__(inner=inner, **({"repeats": repeats} if repeats > 1 else {}),
                         **({"pick": pick} if pick != "best" else {}), **({"joint": True} if joint else {}),
                         **({"inner_trees": inner_trees} if inner_trees != INNER_TREES else {}),
                         **({"refit_trees": refit_trees} if refit_trees else {}),
                         **({"also": also} if also else {}))
        self.also = also_named(also)  # learners left out of the candidates, added (``also=knn``)
        self.pick, self.joint = pick, joint
        self.inner, self.choices, self.refit_trees, self.repeats = inner, choices, refit_trees, repeats
        self.inner_trees = inner_trees

    def pool(self) -> tuple[Learner, ...]:
        """The candidates: ``choices``, or every registered one (``candidates``) and then, in
        every setting of its grid, each learner ``also`` names."""
        if self.choices is not None:
            return tuple(self.choices)
        from delibctl.registry import LEARNERS

        added = [cls(**params) for cls in map(LEARNERS.load, self.also) for params in cls.grid]
        return (*candidates(), *added)

    def inner_held_out(self, pool: tuple[Learner, ...], features: np.ndarray, loss: np.ndarray, seed: int,
                       cost: np.ndarray | None = None, predict: Predict = arms_chosen) -> list[np.ndarray]:
        """Per candidate, ``predict`` of its models on the inner folds they were not fitted on,
        the ``repeats`` inner splits of these instances one after the other (each split anew,
        so that a choice rests less on one split). Forests with ``inner_trees`` trees."""
        splits = [inner_folds(len(loss), self.inner, seed + r, self.name)
                  for r in range(self.repeats)]
        return [np.concatenate([held_out(resized(c, self.inner_trees), features, loss, f, seed + r, cost, predict)
                                for r, f in enumerate(splits)]) for c in pool]

    def scored(self, features: np.ndarray, loss: np.ndarray, seed: int,
               cost: np.ndarray | None = None) -> InnerScores:
        """Every candidate's held-out choices on the inner folds (``inner_held_out``)."""
        pool = self.pool()
        chosen = np.column_stack(self.inner_held_out(pool, features, loss, seed, cost)).astype(np.int64)
        return InnerScores(pool, chosen, np.tile(loss, (self.repeats, 1)))

    def refit(self, learner: Learner, features: np.ndarray, loss: np.ndarray, seed: int,
              cost: np.ndarray | None) -> Model:
        return resized(learner, self.refit_trees).fit(features, loss, seed, cost)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> AutoModel:
        inner = self.scored(features, loss, seed, cost)
        means = inner.means()
        # ties to the earlier (simpler) candidate; or the earliest within one standard error
        best = int(np.argmin(means)) if self.pick == "best" else inner.within_one_se()
        choice = Choice(inner.pool[best].describe(), tuple((c.describe(), float(m)) for c, m in zip(inner.pool, means)))
        return AutoModel(self.refit(inner.pool[best], features, loss, seed, cost), choice, inner.chosen[:, best])

    def fit_scheduled(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None,
                      schedules: Schedules) -> tuple[Model, Presolver]:
        """``joint``: the candidate and the pre-solver chosen together, every candidate's held-out
        choices scored with the best pre-solver ahead of them (or none), the lowest taken; so a
        single best after a pre-solver (a static schedule) competes with a selector alone.
        Otherwise (the default), and with ``pick=1se``, the candidate is chosen as ``fit``
        chooses it and the pre-solver searched for it (``Learner.fit_scheduled``)."""
        if self.pick != "best" or not self.joint:
            return super().fit_scheduled(features, loss, seed, cost, schedules)
        inner = self.scored(features, loss, seed, cost)
        tiled = schedules.tiled(self.repeats)
        options = [tiled.best(inner.loss, inner.chosen[:, c]) for c in range(len(inner.pool))]
        best = min(range(len(options)), key=lambda c: (options[c][1], c))
        choice = Choice(inner.pool[best].describe(), tuple((c.describe(), m) for c, (_, m) in zip(inner.pool, options)))
        model = AutoModel(self.refit(inner.pool[best], features, loss, seed, cost), choice, inner.chosen[:, best])
        return model, options[best][0]
