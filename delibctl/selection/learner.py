"""What every learner of the selection core is: ``fit(features, loss, seed) -> Model``.

``features`` is (instances, features), NaN where a value is missing; ``loss`` is (instances,
arms), lower is better, NaN where the arm was not scored on the instance (the robot's training
scores one arm per cycle; an ASlib scenario scores them all). A model's ``choose`` gives an arm
index per row. Also here, since every learner's default pre-solver search needs them: folds
and held-out choices (a model's choices on the rows it was not fitted on). Nothing here reads a
file or keeps global state.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from delibctl.seeding import rng

if TYPE_CHECKING:
    from delibctl.selection.presolve import Presolver, Schedules


class Model(ABC):
    """A fitted selector. ``held_out``: where the fit ran its own inner cross-validation, the
    chosen configuration's held-out arm on each training row, every repeated split's one after
    the other (so its length is a whole multiple of the rows; None otherwise)."""

    held_out: np.ndarray | None = None

    @abstractmethod
    def choose(self, features: np.ndarray) -> np.ndarray:
        """The chosen arm's index for every row of ``features``."""


class PredictsLoss(Model):
    """A model that predicts every arm's loss (a regression), not only the best arm: what a
    soft ensemble (``stack``) averages. ``expected`` is on the model's own ``scale``."""

    scale: LossScale

    @abstractmethod
    def expected(self, features: np.ndarray) -> np.ndarray:
        """The predicted scaled loss of every arm per row (+inf for an arm never scored)."""

    def predicted_loss(self, features: np.ndarray) -> np.ndarray:
        """The predicted loss of every arm per row, in the loss's own units."""
        return self.scale.inverse(self.expected(features))


class Learner(ABC):
    """A way to learn a selector. Subclass, give it a ``name`` and register it in LEARNERS.

    ``grid`` lists the hyperparameter settings ``auto`` cross-validates (``in_auto`` says
    whether it considers the learner at all); ``extra`` names the package extra the learner needs, so a
    missing one is a one-line error naming it."""

    name: ClassVar[str]
    summary: ClassVar[str] = ""  # one line for `aslib learners`
    extra: ClassVar[str | None] = None
    grid: ClassVar[tuple[dict[str, Any], ...]] = ({},)
    in_auto: ClassVar[bool] = True  # among ``auto``'s candidates
    uses_features: ClassVar[bool] = True  # False: computes no features, so pays no feature cost
    # Settings whose value may be a name instead of a number (max_features=sqrt).
    named_values: ClassVar[dict[str, tuple[str, ...]]] = {}

    def __init__(self, **params: Any) -> None:
        self.params = params

    @abstractmethod
    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        """A model of these instances; ``seed`` fixes any randomness of the fit. ``cost`` is a
        second measure of every arm (the paper's reasoning time), used only by the paper's
        ``tolerance`` rule: the cheapest arm within a tolerance of the best."""

    def fit_scheduled(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None,
                      schedules: Schedules) -> tuple[Model, Presolver]:
        """A model and the pre-solver to put ahead of it (``presolve.NONE``: none), both from these
        instances alone. By default the model is fitted as ``fit`` fits it, and the pre-solver
        is searched against its held-out arms on these rows: its own inner cross-validation's
        (``Model.held_out``), else a 5-fold cross-validation of it here. A learner that chooses
        among candidates (``auto``, ``ensemble``) overrides this to choose both at once."""
        model = self.fit(features, loss, seed, cost)
        held = model.held_out
        if held is None:
            folds = inner_folds(len(loss), 5, seed, self.name)
            held = held_out_choices(self, features, loss, folds, seed, cost)
        # Every repeated inner split's arms: a pre-solver chosen on two splits rests less on one.
        times, rest = divmod(len(held), len(loss))
        if rest or not times:
            raise ValueError(f"{self.name}: {len(held)} held-out arms for {len(loss)} rows")
        return model, schedules.tiled(times).best(np.tile(loss, (times, 1)), held)[0]

    @classmethod
    def from_params(cls, given: dict[str, str]) -> Learner:
        """The learner built from ``KEY=VALUE`` text (``aslib evaluate --param``), each value
        read as the type of the setting's default; an unknown key is a one-line error."""
        import inspect

        settings = {n: p.default for n, p in inspect.signature(cls.__init__).parameters.items()
                    if n != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
        settings.pop("choices", None)  # auto's candidates are learners, not text
        built: dict[str, Any] = {}
        for key, text in given.items():
            if key not in settings:
                from delibctl.parsing import unknown

                if not settings:  # "choose from" nothing would read as a list left out
                    raise ValueError(f"--param: {cls.name}: unknown setting {key!r} ({cls.name} has no settings)")
                raise ValueError(f"--param: {cls.name}: {unknown('setting', key, sorted(settings))}")
            built[key] = _typed(text, settings[key], key, cls.named_values.get(key, ()))
        return cls(**built)

    def describe(self) -> str:
        shown = ", ".join(f"{k}={v}" for k, v in sorted(self.params.items()))
        return f"{self.name}({shown})" if shown else self.name


class LossLearner(Learner):
    """A learner whose models predict every arm's loss (``PredictsLoss``)."""

    @abstractmethod
    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int,
            cost: np.ndarray | None = None) -> PredictsLoss:
        """A model predicting every arm's loss on these instances."""


def _typed(text: str, default: Any, key: str, names: tuple[str, ...] = ()) -> Any:
    """``text`` as the type of ``default``: bool, a whole number for an int, a number for a
    float (or one of ``names``, the setting's named values, e.g. max_features=sqrt); a str
    default stays text."""
    if isinstance(default, bool):
        if text.lower() in ("true", "1", "yes"):
            return True
        if text.lower() in ("false", "0", "no"):
            return False
        raise ValueError(f"--param {key}: expected true or false, got {text!r}")
    if text in names:
        return text
    if isinstance(default, int):
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"--param {key}: expected a whole number, got {text!r}") from None
    if isinstance(default, float):
        try:
            return float(text)
        except ValueError:
            also = f" or one of {', '.join(names)}" if names else ""
            raise ValueError(f"--param {key}: expected a number{also}, got {text!r}") from None
    return text


def whole_at_least(key: str, value: int, low: int) -> None:
    """A count setting (trees, instances per leaf) must be a whole number of at least ``low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{key}: must be a whole number of at least {low}, got {value!r}")


def positive_finite(key: str, value: float) -> None:
    """A scale setting (a penalty, a kernel width) must be a finite number above 0 (an
    infinite C would make the solver run without end)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{key}: must be a finite number above 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class Imputer:
    """Missing feature values become the training median (0 where a feature was never known):
    trees need a number, and the median moves no split far from where the known values are."""

    fill: np.ndarray

    @staticmethod
    def learn(features: np.ndarray) -> Imputer:
        known = np.where(np.isfinite(features), features, np.nan)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: fill 0
                fill = np.nanmedian(known, axis=0) if len(known) else np.zeros(features.shape[1])
        return Imputer(np.nan_to_num(fill))

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(features), features, self.fill[None, :])


@dataclass(frozen=True, slots=True)
class LossScale:
    """What the regressions fit: log10(1 + loss - low) when the losses are runtimes spanning
    orders of magnitude (as LLAMA and AutoFolio fit log runtime), the loss itself otherwise.
    ``low`` shifts a loss that can be negative (a maximised quality, negated)."""

    log: bool
    low: float

    @staticmethod
    def learn(loss: np.ndarray, log: bool | None = None) -> LossScale:
        known = loss[np.isfinite(loss)]
        low = float(known.min()) if known.size else 0.0
        if log is None:  # runtimes: positive, and the largest 100x the median or more
            log = bool(known.size) and low >= 0 and float(known.max()) > 100 * max(float(np.median(known)), 1e-9)
        return LossScale(bool(log), min(low, 0.0))

    def __call__(self, loss: np.ndarray) -> np.ndarray:
        return np.log10(1.0 + loss - self.low) if self.log else loss

    def inverse(self, scaled: np.ndarray) -> np.ndarray:
        """The loss whose scaled value is ``scaled`` (inverse of ``__call__``)."""
        return np.power(10.0, scaled) - 1.0 + self.low if self.log else scaled

    def clipped(self, loss: np.ndarray) -> np.ndarray:
        """``loss`` scaled, a prediction below ``low`` taken as ``low`` (a linear model can
        predict a runtime below any seen, where the log is not defined)."""
        return self(np.maximum(loss, self.low) if self.log else loss)


def arm_means(loss: np.ndarray) -> np.ndarray:
    """Each arm's mean loss over the instances it was scored on (+inf for an arm never scored)."""
    scored = np.isfinite(loss)
    sums = np.where(scored, loss, 0.0).sum(axis=0)
    n = scored.sum(axis=0)
    return np.where(n > 0, sums / np.maximum(n, 1), np.inf)


def lowest(values: np.ndarray, tiebreak: np.ndarray) -> np.ndarray:
    """Per row, the column with the lowest value; ties to the lower ``tiebreak`` (the pooled
    mean), then to the earlier column."""
    order = np.lexsort((np.broadcast_to(tiebreak, values.shape), values), axis=1)
    return order[:, 0].astype(np.int64)


def sklearn_missing(learner: str) -> str:
    return (f"--selector {learner}: needs scikit-learn, which is not installed: "
            "pip install 'delibctl[learn]'")


def need_sklearn(learner: str) -> None:
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise ValueError(sklearn_missing(learner)) from None


# ------------------------------------------------------------- folds and held-out choices


def kfold(n: int, k: int, seed: int) -> np.ndarray:
    """A fold (0..k-1) for each of ``n`` instances: a seeded shuffle dealt round robin."""
    folds = np.empty(n, dtype=np.int64)
    folds[rng(seed, n, k).permutation(n)] = np.arange(n) % k
    return folds


def inner_folds(n: int, k: int, seed: int, who: str) -> np.ndarray:
    """:func:`kfold` of a training set's ``n`` instances into ``min(k, n)`` inner folds. One
    instance cannot be split (its only fold would train on nothing): a one-line error naming
    ``who`` asked, not the fitting library's complaint about an empty array."""
    if n < 2:
        instances = "1 instance" if n == 1 else f"{n} instances"
        raise ValueError(f"{who}: cannot cross-validate inside a training set of {instances}"
                         " (it needs at least 2; the scenario's folds leave too few)")
    return kfold(n, min(k, n), seed)


def held_out_loss(loss: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """The loss of the chosen arm per row (NaN where that arm was not scored)."""
    return loss[np.arange(len(loss)), chosen]


Predict = Callable[[Model, np.ndarray], np.ndarray]


def arms_chosen(model: Model, features: np.ndarray) -> np.ndarray:
    return model.choose(features)


def held_out(learner: Learner, features: np.ndarray, loss: np.ndarray, folds: np.ndarray, seed: int,
             cost: np.ndarray | None = None, predict: Predict = arms_chosen) -> np.ndarray:
    """``predict(model, features)`` for each instance, by a model fitted without its fold (an
    arm per row by default; any array with a row per instance)."""
    out: np.ndarray | None = None
    for fold in np.unique(folds):
        test = folds == fold
        model = learner.fit(features[~test], loss[~test], seed, None if cost is None else cost[~test])
        part = predict(model, features[test])
        if out is None:
            out = np.zeros((len(loss), *part.shape[1:]), dtype=part.dtype)
        out[test] = part
    return np.zeros(0, dtype=np.int64) if out is None else out


def held_out_choices(learner: Learner, features: np.ndarray, loss: np.ndarray, folds: np.ndarray,
                     seed: int, cost: np.ndarray | None = None) -> np.ndarray:
    """Each instance's arm, chosen by a model fitted without its fold."""
    return held_out(learner, features, loss, folds, seed, cost).astype(np.int64)


def cross_validate(learner: Learner, features: np.ndarray, loss: np.ndarray, folds: np.ndarray,
                   seed: int, cost: np.ndarray | None = None) -> np.ndarray:
    """Each instance's loss under a model fitted without its fold."""
    return held_out_loss(loss, held_out_choices(learner, features, loss, folds, seed, cost))
