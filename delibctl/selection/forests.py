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

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from delibctl.selection.classes import ConstantModel
from delibctl.selection.learner import (
    Imputer,
    Learner,
    LossLearner,
    LossScale,
    Model,
    PredictsLoss,
    arm_means,
    lowest,
    need_sklearn,
    positive_finite,
    whole_at_least,
)

FORESTS = ("random", "extra")  # Breiman's random forest, or extremely randomised trees (faster)
# What a regression forest fits: ``auto`` the log of a loss that spans orders of magnitude (as
# AutoFolio fits log runtime), ``log`` always, ``raw`` the loss itself (LLAMA's regr.randomForest
# fits PAR10 as it is: a leaf's mean is then the expected PAR10 the selector is scored on).
SCALES: dict[str, bool | None] = {"auto": None, "log": True, "raw": False}


def forest_class_name(kind: str) -> str:
    """``kind`` if it names a forest (FORESTS), else a one-line error listing them."""
    if kind not in FORESTS:
        raise ValueError(f"forest: unknown {kind!r} ({', '.join(FORESTS)})")
    return kind


def forest_class(kind: str, task: str) -> Any:
    """scikit-learn's forest of ``kind`` for ``task`` (regression or classification)."""
    from sklearn import ensemble

    forest_class_name(kind)
    prefix = "RandomForest" if kind == "random" else "ExtraTrees"
    return getattr(ensemble, prefix + ("Regressor" if task == "regression" else "Classifier"))


MAX_FEATURES_NAMES = ("sqrt", "log2")


def max_features_of(value: float | str) -> float | str:
    """A forest's features per split as scikit-learn takes it: a fraction in (0, 1] or a rule's
    name. ``--param`` text arrives as text where the default is a name (``sqrt``), so a number
    given as text is read as the number; anything else is a one-line error."""
    if isinstance(value, str) and value not in MAX_FEATURES_NAMES:
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"max_features: expected a fraction in (0, 1] or one of "
                             f"{', '.join(MAX_FEATURES_NAMES)}, got {value!r}") from None
    if not isinstance(value, str) and not 0 < float(value) <= 1:
        raise ValueError(f"max_features: must be in (0, 1], got {value}")
    return value if isinstance(value, str) else float(value)


@dataclass(frozen=True)
class Complete:
    """The training instances on which every arm was scored (what a classifier of the best arm
    and the linear regression learn from): their imputer, rows and scaled loss."""

    imputer: Imputer
    rows: np.ndarray
    target: np.ndarray
    scale: LossScale

    @staticmethod
    def of(learner: str, features: np.ndarray, loss: np.ndarray, log: bool | None = None) -> Complete:
        need_sklearn(learner)
        rows = np.isfinite(loss).all(axis=1)
        if not rows.any():
            raise ValueError(f"{learner}: needs instances on which every arm was scored")
        scale = LossScale.learn(loss, log=log)
        return Complete(Imputer.learn(features), rows, scale(loss[rows]), scale)

    def best(self, loss: np.ndarray, weighted: bool) -> tuple[np.ndarray, np.ndarray]:
        """Each row's best arm (ties to the better pooled mean) and how much choosing it matters
        there (worst minus best scaled loss; 1 everywhere when not ``weighted``)."""
        best = lowest(self.target, arm_means(loss))
        spread = self.target.max(axis=1) - self.target.min(axis=1)
        return best, spread if weighted else np.ones(len(self.target))


@dataclass(frozen=True)
class RegressionModel(PredictsLoss):
    imputer: Imputer
    forests: tuple[Any, ...]  # one joint forest, or one per arm (None: never scored, never chosen)
    pooled: np.ndarray
    scale: LossScale

    def expected(self, features: np.ndarray) -> np.ndarray:
        """Predicted (scaled) loss of every arm per row; +inf for an arm never scored."""
        x = self.imputer(features)
        if len(self.forests) == 1 and len(self.pooled) > 1:  # the joint forest
            return np.asarray(self.forests[0].predict(x)).reshape(len(x), -1)
        cols = [np.full(len(x), np.inf) if f is None else f.predict(x) for f in self.forests]
        return np.column_stack(cols)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(self.expected(features), self.pooled)


class Regression(LossLearner):
    """Per-arm random-forest regression of the (log) loss: by default extremely randomised
    trees (Geurts et al. 2006) on sqrt(features) per split, one joint forest where every arm
    was scored on every instance."""

    name = "regression"
    summary = "random forest of every arm's (log) loss; the best prediction"
    extra = "learn"
    grid = ({"forest": "extra", "max_features": "sqrt"}, {"forest": "extra", "max_features": 0.5},
            {"forest": "random", "max_features": 0.5})

    def __init__(self, trees: int = 100, max_features: float | str = "sqrt", min_samples_leaf: int = 1,
                 joint: bool = True, forest: str = "extra", scale: str = "auto") -> None:
        if scale not in SCALES:
            raise ValueError(f"scale: expected one of {', '.join(SCALES)}, got {scale!r}")
        whole_at_least("trees", trees, 1)
        whole_at_least("min_samples_leaf", min_samples_leaf, 1)
        forest_class_name(forest)
        super().__init__(trees=trees, max_features=max_features, min_samples_leaf=min_samples_leaf, forest=forest,
                         **({} if joint else {"joint": False}), **({} if scale == "auto" else {"scale": scale}))
        self.trees, self.max_features, self.min_samples_leaf = trees, max_features_of(max_features), min_samples_leaf
        self.joint, self.forest, self.scale = joint, forest, scale

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> RegressionModel:
        need_sklearn(self.name)
        RandomForestRegressor = forest_class(self.forest, "regression")

        imputer = Imputer.learn(features)
        x, scale = imputer(features), LossScale.learn(loss, log=SCALES[self.scale])
        target = scale(loss)
        if self.joint and loss.shape[1] > 1 and np.isfinite(target).all():
            # Every arm scored on every instance: one forest predicts all arms at once, its
            # splits chosen for what separates the arms (faster, and better on small scenarios).
            # (One arm: its own forest below, fitted on a vector, as scikit-learn asks.)
            forest = RandomForestRegressor(n_estimators=self.trees, max_features=self.max_features,
                                           min_samples_leaf=self.min_samples_leaf, random_state=seed, n_jobs=1)
            return RegressionModel(imputer, (forest.fit(x, target),), arm_means(loss), scale)
        forests: list[Any] = []
        for arm in range(loss.shape[1]):
            rows = np.isfinite(target[:, arm])
            if not rows.any():
                forests.append(None)
                continue
            forest = RandomForestRegressor(n_estimators=self.trees, max_features=self.max_features,
                                           min_samples_leaf=self.min_samples_leaf, random_state=seed + arm, n_jobs=1)
            forests.append(forest.fit(x[rows], target[rows, arm]))
        return RegressionModel(imputer, tuple(forests), arm_means(loss), scale)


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
    summary = "a cost-sensitive forest per pair of arms; the pairs vote"
    extra = "learn"
    in_auto = False  # k(k-1)/2 forests per fit: too slow to cross-validate inside every fold

    named_values: ClassVar[dict[str, tuple[str, ...]]] = {"max_features": MAX_FEATURES_NAMES}

    def __init__(self, trees: int = 50, max_features: float | str = 0.5) -> None:
        whole_at_least("trees", trees, 1)
        super().__init__(trees=trees, max_features=max_features)
        self.trees, self.max_features = trees, max_features_of(max_features)

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> PairwiseModel:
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


@dataclass(frozen=True)
class ClassificationModel(Model):
    imputer: Imputer
    forest: Any
    arms: np.ndarray  # the forest's classes, as arm indices

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.arms[np.argmax(self.forest.predict_proba(self.imputer(features)), axis=1)]


class Classification(Learner):
    """A random forest classifies each instance to its best arm, each training instance
    weighted by how much the choice matters there (worst minus best loss; LLAMA's
    ``classif.randomForest`` with costs, as AutoFolio weights it)."""

    name = "classification"
    summary = "cost-sensitive random forest of the best arm"
    extra = "learn"
    grid = ({"forest": "extra", "trees": 100},)

    named_values: ClassVar[dict[str, tuple[str, ...]]] = {"max_features": MAX_FEATURES_NAMES}

    def __init__(self, trees: int = 200, max_features: float | str = 0.5, weighted: bool = True,
                 forest: str = "random") -> None:
        whole_at_least("trees", trees, 1)
        forest_class_name(forest)
        super().__init__(trees=trees, max_features=max_features, weighted=weighted, forest=forest)
        self.trees, self.max_features, self.weighted = trees, max_features_of(max_features), weighted
        self.forest = forest

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> Model:
        data = Complete.of(self.name, features, loss)
        RandomForestClassifier = forest_class(self.forest, "classification")
        best, weight = data.best(loss, self.weighted)
        if len(np.unique(best)) < 2 or not (weight > 0).any():
            return ConstantModel(int(np.bincount(best).argmax()))
        keep = weight > 0
        forest = RandomForestClassifier(n_estimators=self.trees, max_features=self.max_features,
                                        random_state=seed, n_jobs=1)
        forest.fit(data.imputer(features[data.rows][keep]), best[keep], sample_weight=weight[keep])
        return ClassificationModel(data.imputer, forest, forest.classes_.astype(np.int64))


@dataclass(frozen=True)
class KernelModel(Model):
    imputer: Imputer
    scaler: Any  # signed log, then standardisation
    svc: Any
    arms: np.ndarray

    def choose(self, features: np.ndarray) -> np.ndarray:
        return self.arms[self.svc.predict(self.scaler.transform(self.imputer(features)))]


class SupportVectors(Learner):
    """A cost-sensitive support-vector classifier (RBF kernel) of each instance's best arm, on
    standardised features (signed log first: instance features span orders of magnitude);
    LLAMA's ``classif.ksvm``, the best published model on three of the seven scenarios.

    ``gamma`` is the kernel width as a multiple of scikit-learn's ``scale`` heuristic,
    1 / (features x variance), so one grid fits scenarios with 20 or 200 features; auto
    cross-validates C x gamma, the usual RBF grid (Hsu, Chang & Lin's guide), around it."""

    name = "svm"
    summary = "cost-sensitive RBF support-vector classifier of the best arm"
    extra = "learn"
    grid = tuple({"C": c, "gamma": g} for c in (1.0, 10.0, 100.0) for g in (0.3, 1.0, 3.0))

    def __init__(self, C: float = 1.0, gamma: float = 1.0, weighted: bool = True) -> None:
        positive_finite("C", C)
        positive_finite("gamma", gamma)
        super().__init__(C=C, weighted=weighted, **({} if gamma == 1.0 else {"gamma": gamma}))
        self.C, self.gamma, self.weighted = C, gamma, weighted

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> Model:
        data = Complete.of(self.name, features, loss)
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import FunctionTransformer, StandardScaler
        from sklearn.svm import SVC

        best, weight = data.best(loss, self.weighted)
        keep = weight > 0
        if len(np.unique(best[keep])) < 2:
            return ConstantModel(int(np.bincount(best).argmax()))
        arms, label = np.unique(best[keep], return_inverse=True)
        x = data.imputer(features[data.rows][keep])
        scaler = make_pipeline(FunctionTransformer(signed_log), StandardScaler()).fit(x)
        z = scaler.transform(x)
        width = self.gamma / (z.shape[1] * float(z.var()) or 1.0)  # gamma=1: scikit-learn's "scale"
        svc = SVC(C=self.C, gamma=width, random_state=seed)
        svc.fit(z, label, sample_weight=weight[keep] / weight[keep].mean())
        return KernelModel(data.imputer, scaler, svc, arms.astype(np.int64))


def signed_log(x: np.ndarray) -> np.ndarray:
    return np.sign(x) * np.log1p(np.abs(x))


@dataclass(frozen=True)
class LinearModel(PredictsLoss):
    imputer: Imputer
    pipeline: Any
    pooled: np.ndarray
    scale: LossScale

    def expected(self, features: np.ndarray) -> np.ndarray:
        return np.asarray(self.pipeline.predict(self.imputer(features))).reshape(len(features), -1)

    def choose(self, features: np.ndarray) -> np.ndarray:
        return lowest(self.expected(features), self.pooled)


class Linear(LossLearner):
    """Linear regression of every arm's loss, the best prediction chosen (LLAMA's ``regr.lm``,
    the best published model on BNSL-2016): on the raw features and loss by default (ordinary
    least squares, ``alpha`` 0), or ridge (``alpha`` > 0); ``log`` fits the log loss on
    signed-log features instead. Features are standardised. Needs every arm scored on every
    training instance."""

    name = "linear"
    summary = "linear (least-squares or ridge) regression of every arm's loss; the best prediction"
    extra = "learn"
    grid = ({"alpha": 0.0}, {"alpha": 10.0}, {"alpha": 10.0, "log": True})

    def __init__(self, alpha: float = 0.0, log: bool = False) -> None:
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"alpha: must be a finite number of at least 0, got {alpha}")
        super().__init__(alpha=alpha, **({"log": True} if log else {}))
        self.alpha, self.log = alpha, log

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> LinearModel:
        data = Complete.of(self.name, features, loss, log=self.log)
        from sklearn.linear_model import LinearRegression, Ridge
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import FunctionTransformer, StandardScaler

        steps: list[Any] = [FunctionTransformer(signed_log)] if self.log else []
        regression = Ridge(alpha=self.alpha) if self.alpha > 0 else LinearRegression()
        pipeline = make_pipeline(*steps, StandardScaler(), regression)
        pipeline.fit(data.imputer(features[data.rows]), data.target)
        return LinearModel(data.imputer, pipeline, arm_means(loss), data.scale)
