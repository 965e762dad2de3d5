"""Online coordination policies: selectors that keep learning while they act (issue 14).

The paper's coordinator learns offline and then selects greedily. These policies start from the
same learnt profiles and go on learning from the feedback of their own choices (bandit
feedback: only the arm that acted is scored), choosing over the (process, budget) arms of each
problem class with the coordinator's pooled fallback where a class has not seen an arm.

**Objective.** Each maximises one stated scalar utility that charges for reasoning time, so it
does not simply buy the largest budget::

    u(arm) = -(expected error (m) + lambda * modelled time (ms))

``lambda`` (param ``lambda``, m per ms) defaults to ``tolerance / (largest budget - smallest
budget)``: an arm may be worse by the coordinator's tolerance (chosen on the tuning seeds) if it
saves the whole range of budgets. No new constant is tuned for these policies: their other
defaults are the textbook values or derived from the tuned tolerance and alpha (documented per
policy below and in docs/decisions.md).

**State.** Per (class, arm): a weighted count ``n``, the weighted mean error ``m``, the mean
modelled time ``tau`` and the weighted second moment (for Thompson). The learnt profiles seed
it: an arm's Q with a pseudo-count of ``min(count, prior)`` (param ``prior``, default 1: the
profiles say where to start, the feedback soon outweighs them). An arm the class has not seen
takes its pooled statistics (all classes), as the coordinator does.

Every choice carries its propensity (the probability of that arm under the policy at that
moment), which the store keeps for off-policy evaluation.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from delibctl.coordination.profiles import Arm, ProfileTable
from delibctl.coordination.selectors import Choice, Feedback, Selector, SelectorContext
from delibctl.parsing import nonnegative_number


class PolicyError(ValueError):
    """A bad ``--param`` (named in one line)."""


@dataclass
class _Stats:
    n: float = 0.0  # weighted count
    m: float = 0.0  # weighted mean error (m)
    s2: float = 0.0  # weighted mean squared error
    tau: float = 0.0  # mean modelled time (ms)

    def add(self, error: float, ms: float, weight: float = 1.0) -> None:
        total = self.n + weight
        self.m += weight * (error - self.m) / total
        self.s2 += weight * (error * error - self.s2) / total
        self.tau += weight * (ms - self.tau) / total
        self.n = total

    def discount(self, gamma: float) -> None:
        self.n *= gamma

    @property
    def var(self) -> float:
        return max(self.s2 - self.m * self.m, 0.0)


def _params(name: str, given: Mapping[str, str], defaults: Mapping[str, float]) -> dict[str, float]:
    """The policy's parameters: its defaults, with the given ``KEY=VALUE`` numbers."""
    out = dict(defaults)
    for key, raw in given.items():
        if key not in defaults:
            raise PolicyError(f"--param: {name} has no parameter {key!r} (its parameters: {', '.join(sorted(defaults))})")
        out[key] = nonnegative_number(raw, not_a_number=f"--param: {key}={raw!r}: expected a number",
                                      out_of_range=f"--param: {key} must be a finite number >= 0, got {raw}",
                                      error=PolicyError)
    return out


class OnlinePolicy(Selector):
    """The shared machinery: utility, per-class statistics seeded from the profiles, pooled
    fallback, learning from feedback. Subclasses say how to choose (``policy``)."""

    reads_profiles = True
    learns_online = True
    takes_params = True
    # Parameters beyond the shared ``lambda`` and ``prior`` (name -> default; None: derived
    # in ``build`` from the settings).
    extra: ClassVar[dict[str, float | None]] = {}

    @classmethod
    def build(cls, context: SelectorContext) -> "Selector":
        learning = context.learning
        budgets = [t for _, t in context.arms]
        span = max(budgets) - min(budgets) if len(budgets) > 1 else 1.0
        tolerance = context.rule.tolerance if context.rule else (learning.tolerance if learning else 0.1)
        alpha = learning.alpha if learning else 0.3
        defaults: dict[str, float] = {"lambda": tolerance / span if span > 0 else 0.0, "prior": 1.0}
        derived = cls.derived_defaults(tolerance=tolerance, alpha=alpha, profiles=context.profiles, arms=len(context.arms))
        defaults.update({k: (derived[k] if v is None else v) for k, v in cls.extra.items()})
        params = _params(context.name, dict(context.params), defaults)
        return cls(context.name, context.arms, context.profiles, params,
                   min_count=learning.min_count if learning else 1)

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {}

    @classmethod
    def check_params(cls, name: str, params: Mapping[str, str]) -> None:
        """Refuse (PolicyError, one line) a parameter the policy does not have or a bad value,
        before anything runs."""
        _params(name, params, {"lambda": 0.0, "prior": 0.0, **{k: 0.0 for k in cls.extra}})

    def __init__(self, name: str, arms: tuple[Arm, ...], profiles: ProfileTable, params: Mapping[str, float], *,
                 min_count: int = 1) -> None:
        self.name = name
        self.arms = arms
        self.params = dict(params)
        self.lam = params["lambda"]
        self.index = {a: i for i, a in enumerate(arms)}
        self._profiles = profiles
        self._min_count = min_count
        self._classes: dict[int, list[_Stats]] = {}
        self._pooled = [_Stats() for _ in arms]  # every class's feedback, for arms a class lacks

    # -- state ----------------------------------------------------------------------------
    def stats(self, problem_class: int) -> list[_Stats]:
        """The class's statistics, seeded from the profiles on first sight."""
        got = self._classes.get(problem_class)
        if got is None:
            got = []
            for d, t in self.arms:
                own = self._profiles.get((problem_class, d, t))
                s = _Stats()
                if own.count >= self._min_count:
                    s.add(own.q, t, min(float(own.count), self.params["prior"]) or 1e-9)
                got.append(s)
            self._classes[problem_class] = got
        return got

    def estimates(self, problem_class: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per arm: (mean error, mean modelled ms, weighted count) with the pooled fallback; an
        arm known nowhere has count 0 and the mean of the known arms (so it is tried)."""
        own = self.stats(problem_class)
        # Rows of plain floats, made arrays once (writing an array's elements one by one costs
        # more than the lists): this runs every cycle.
        rows: list[tuple[float, float, float]] = []
        for i, ((d, t), s) in enumerate(zip(self.arms, own)):
            pooled = self._pooled[i]
            if s.n > 0:
                rows.append((s.m, s.tau, s.n))
            elif pooled.n > 0:
                rows.append((pooled.m, pooled.tau, 0.0))
            else:
                prior = self._profiles.pooled((d, t))
                rows.append((prior.q if prior.count else math.nan, t, 0.0))
        m, tau, n = (np.array(column, dtype=float) for column in zip(*rows))
        if np.isnan(m).any():
            known = m[~np.isnan(m)]
            m[np.isnan(m)] = known.mean() if known.size else 0.0
        return m, tau, n

    def utility(self, m: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return -(m + self.lam * tau)

    def observe(self, feedback: Feedback) -> None:
        i = self.index.get((feedback.process, feedback.budget_ms))
        if i is None:
            return
        self.learn(self.stats(feedback.problem_class), i, feedback)
        self._pooled[i].add(feedback.error, feedback.modelled_ms)

    def learn(self, own: list[_Stats], i: int, feedback: Feedback) -> None:
        own[i].add(feedback.error, feedback.modelled_ms)

    # -- choosing ---------------------------------------------------------------------------
    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        probs, source = self.policy(problem_class, rng)
        k = _choice(rng, probs) if not _one_hot(probs) else int(np.argmax(probs))
        d, t = self.arms[k]
        return Choice(d, t, source, exploration=source == "explore", propensity=float(probs[k]))

    def policy(self, problem_class: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """The probability of each arm this cycle, and what to call the choice."""
        raise NotImplementedError

    def probabilities(self, problem_class: int) -> dict[Arm, float]:
        """The policy as it stands, for off-policy evaluation (Thompson: estimated by sampling)."""
        probs, _ = self.policy(problem_class, np.random.default_rng(0))
        return {a: float(p) for a, p in zip(self.arms, probs) if p > 0}


def _choice(rng: np.random.Generator, p: np.ndarray) -> int:
    """``rng.choice(len(p), p=p)`` as numpy's Generator draws it (one uniform, searched in the
    normalised cumulative sum), without the validation of ``p`` that costs two thirds of the call:
    the same arm and the same generator state after (tests/test_policies.py holds it to numpy)."""
    cdf = p.cumsum()
    cdf /= cdf[-1]
    return int(cdf.searchsorted(rng.random(), side="right"))


def _one_hot(p: np.ndarray) -> bool:
    """``np.isclose(p.max(), 1.0)``, its default tolerances written out (numpy's isclose costs
    20 us a call, a tenth of a policy's work per cycle)."""
    return abs(float(p.max()) - 1.0) <= 1e-08 + 1e-05 * 1.0


def _argmax(values: np.ndarray, tau: np.ndarray) -> int:
    """The best value; ties to the cheaper arm (as the coordinator's rules break them), the
    first of equally cheap ones. In plain floats: seven arms are too few for numpy to pay."""
    v = values.tolist()
    bar = float(values.max()) - 1e-12
    best = [i for i, x in enumerate(v) if x >= bar]
    cost = tau.tolist()
    return min(best, key=cost.__getitem__)


def _greedy(values: np.ndarray, tau: np.ndarray) -> np.ndarray:
    p = np.zeros(len(values))
    p[_argmax(values, tau)] = 1.0
    return p


class EpsilonGreedy(OnlinePolicy):
    """With chance ``epsilon`` (default 0.1, the textbook value) a uniformly random arm, else
    the arm of the best estimated utility."""

    extra = {"epsilon": 0.1}

    def policy(self, problem_class: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        m, tau, _ = self.estimates(problem_class)
        eps = min(self.params["epsilon"], 1.0)
        p = (1 - eps) * _greedy(self.utility(m, tau), tau) + eps / len(self.arms)
        return p, "greedy" if eps == 0 else "epsilon-greedy"


def _scale(profiles: ProfileTable, tolerance: float) -> float:
    """The exploration's unit, in metres like the errors it is added to: how far apart the
    learnt Q's are, and at least the tolerance (a difference the coordinator already treats
    as none is no smaller than the noise worth exploring)."""
    qs = [p.q for _, p in profiles if p.count]
    return max(max(qs) - min(qs) if qs else 0.0, tolerance, 1e-3)


class UCB1(OnlinePolicy):
    """Upper confidence bound (Auer et al. 2002): utility + c * sqrt(2 ln N / n), N the class's
    plays; an arm never played in the class first. ``c`` defaults to the spread of the learnt
    Q's, at least the tolerance (the bonus's unit: UCB1 assumes rewards in [0, 1])."""

    extra = {"c": None}

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {"c": _scale(profiles, tolerance)}

    def bonus(self, n: np.ndarray) -> np.ndarray:
        total = max(n.sum(), 1.0)
        return self.params["c"] * np.sqrt(2 * math.log(total) / np.maximum(n, 1e-12))

    def policy(self, problem_class: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        m, tau, n = self.estimates(problem_class)
        untried = n < 1e-9
        if untried.any():
            values = np.where(untried, 0.0, -np.inf) - self.lam * tau  # the cheapest untried arm
            return _greedy(values, tau), "untried"
        return _greedy(self.utility(m, tau) + self.bonus(n), tau), "ucb"


class DiscountedUCB(UCB1):
    """Discounted UCB (Garivier & Moulines 2011): every play in a class discounts its past by
    ``gamma`` (default 1 - alpha, so the mean is the paper's recency-weighted average in the
    limit) and the bonus uses the discounted counts: c * sqrt(xi ln N_gamma / n_gamma), xi = 0.6
    (their condition xi > 1/2)."""

    extra = {"c": None, "gamma": None, "xi": 0.6}

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {"c": _scale(profiles, tolerance), "gamma": 1.0 - alpha}

    def bonus(self, n: np.ndarray) -> np.ndarray:
        total = max(n.sum(), 1.0 + 1e-9)
        return self.params["c"] * np.sqrt(self.params["xi"] * math.log(total) / np.maximum(n, 1e-12))

    def learn(self, own: list[_Stats], i: int, feedback: Feedback) -> None:
        gamma = min(self.params["gamma"], 1.0)
        for s in own:
            s.discount(gamma)
        own[i].add(feedback.error, feedback.modelled_ms)


class SlidingUCB(UCB1):
    """Sliding-window UCB (Garivier & Moulines 2011): the statistics of the class's last
    ``window`` plays only. ``window`` defaults to the number of arms times 2 / alpha - 1
    (rounded): per arm as many plays as the recency-weighted average remembers (an average
    over N plays has the same mean age as it when alpha = 2 / (N + 1)). A window shorter than
    the arms would keep an arm always unplayed in it, and so always tried again."""

    extra = {"c": None, "window": None}

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {"c": _scale(profiles, tolerance), "window": float(arms * max(1, round(2 / alpha - 1)))}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._recent: dict[int, deque[tuple[int, float, float]]] = {}
        self._seed: dict[int, list[_Stats]] = {}
        self._window_stats: dict[int, list[_Stats]] = {}  # the window's, until it moves

    def stats(self, problem_class: int) -> list[_Stats]:
        if problem_class not in self._seed:
            self._seed[problem_class] = super().stats(problem_class)  # the profiles' start
        window = self._recent.get(problem_class)
        if not window:
            return self._seed[problem_class]
        out = self._window_stats.get(problem_class)
        if out is None:  # summed afresh from the window (a running sum would round otherwise)
            out = [_Stats() for _ in self.arms]
            for i, error, ms in window:
                out[i].add(error, ms)
            self._window_stats[problem_class] = out
        return out

    def learn(self, own: list[_Stats], i: int, feedback: Feedback) -> None:
        size = max(1, int(self.params["window"]))
        self._recent.setdefault(feedback.problem_class, deque(maxlen=size)).append(
            (i, feedback.error, feedback.modelled_ms))
        self._window_stats.pop(feedback.problem_class, None)


class Softmax(OnlinePolicy):
    """Boltzmann exploration: each arm with probability proportional to exp(u / T).
    ``temperature`` defaults to the tolerance: an arm worse by the tolerance is chosen e^-1 as
    often as the best."""

    extra = {"temperature": None}

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {"temperature": max(tolerance, 1e-6)}

    def policy(self, problem_class: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        m, tau, _ = self.estimates(problem_class)
        temperature = self.params["temperature"]
        u = self.utility(m, tau)
        if temperature <= 0:
            return _greedy(u, tau), "greedy"
        z = np.exp((u - u.max()) / temperature)
        return z / z.sum(), "softmax"


class Thompson(OnlinePolicy):
    """Gaussian Thompson sampling: per arm a mean error drawn from N(m, sigma^2 / n) with the
    recency-weighted statistics (weights decay by ``gamma``, default 1 - alpha), sigma the arm's
    spread (at least ``sigma0``, default the learnt Q's spread, at least the tolerance); the arm with the best drawn
    utility acts. Its propensity is estimated from ``draws`` (default 256) further draws."""

    extra = {"gamma": None, "sigma0": None, "draws": 256.0}

    @classmethod
    def derived_defaults(cls, *, tolerance: float, alpha: float, profiles: ProfileTable, arms: int) -> dict[str, float]:
        return {"gamma": 1.0 - alpha, "sigma0": _scale(profiles, tolerance)}

    def learn(self, own: list[_Stats], i: int, feedback: Feedback) -> None:
        own[i].discount(min(self.params["gamma"], 1.0))
        own[i].add(feedback.error, feedback.modelled_ms)

    def _draw(self, problem_class: int, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` Thompson choices (arm indices) for the class."""
        m, tau, n = self.estimates(problem_class)
        own = self.stats(problem_class)
        sigma = np.array([max(math.sqrt(s.var), self.params["sigma0"]) for s in own])
        # rng.normal(m, scale, size=(k, arms)) draws loc + scale * z, z standard normal in row
        # order: the same numbers, drawn here without its broadcasting (half its cost).
        mu = m + (sigma / np.sqrt(np.maximum(n, 1.0))) * rng.standard_normal((k, len(self.arms)))
        values = -(mu + self.lam * tau)
        return np.argmax(values, axis=1)

    def policy(self, problem_class: int, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        picks = self._draw(problem_class, rng, max(1, int(self.params["draws"])))
        p = np.bincount(picks, minlength=len(self.arms)).astype(float)
        return p / p.sum(), "thompson"

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        # The choice is one posterior draw; its propensity the share of further draws that pick
        # the same arm (a Monte Carlo estimate: Thompson's probabilities have no closed form).
        # All drawn at once, from one reading of the statistics.
        draws = max(1, int(self.params["draws"]))
        picks = self._draw(problem_class, rng, 1 + draws)
        k = int(picks[0])
        share = float(np.count_nonzero(picks[1:] == k)) / draws
        d, t = self.arms[k]
        return Choice(d, t, "thompson", propensity=max(share, 1.0 / (1 + draws)))
