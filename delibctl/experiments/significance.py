"""The significance tests a study reports, from the t and beta distributions' functions in
``scipy.special`` alone.

``scipy.stats`` takes about a second to import on a busy 2-core host, most of ``report``'s and
``reproduce``'s start-up; these tests need only Student's t and the beta function. The t-tests
repeat ``scipy.stats.ttest_1samp`` / ``ttest_ind(equal_var=False)`` operation for operation
(scipy 1.17: mean, centred second moment times n / (n - 1), ``stdtr``), so they give its floats
bit for bit; tests/test_significance.py holds them to scipy.stats on many samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

ALTERNATIVES = ("two-sided", "less", "greater")


def t_pvalue(t: float, df: float, alternative: str) -> float:
    """p-value of a t statistic with ``df`` degrees of freedom, as scipy.stats' t-tests take it."""
    from scipy.special import stdtr

    if alternative == "less":
        return float(stdtr(df, t))
    if alternative == "greater":
        return float(stdtr(df, -t))
    if alternative == "two-sided":
        return float(2 * stdtr(df, -abs(t)))
    raise ValueError(f"alternative must be one of {', '.join(ALTERNATIVES)}, got {alternative!r}")


def _variance(x: np.ndarray) -> np.float64:
    """The sample variance (ddof 1) as scipy.stats computes it: the centred second moment,
    scaled by n / (n - 1) (not numpy's var, whose floats differ in the last bits)."""
    n = np.float64(len(x))
    return np.mean((x - np.mean(x)) ** 2) * (n / (n - 1))


def one_sample_t_test(d: Sequence[float] | np.ndarray, alternative: str = "two-sided") -> float:
    """p-value of Student's one-sample t-test that the mean of ``d`` is 0 (``scipy.stats.ttest_1samp(d, 0)``;
    a paired test is this on the differences). At least two values; nan when they have no spread."""
    x = np.asarray(d, dtype=float)
    if len(x) < 2:
        raise ValueError(f"a t-test needs at least 2 values, got {len(x)}")
    n = len(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.divide(np.mean(x) - 0.0, np.sqrt(_variance(x) / n))  # minus scipy's popmean, for its -0.0
    return math.nan if math.isnan(t) else t_pvalue(float(t), float(n - 1), alternative)


def welch_test(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided p-value of Welch's unequal-variance t-test (``scipy.stats.ttest_ind(a, b,
    equal_var=False)``); at least two values each."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) < 2 or len(y) < 2:
        raise ValueError(f"Welch's test needs at least 2 values a side, got {len(x)} and {len(y)}")
    vn1, vn2 = _variance(x) / len(x), _variance(y) / len(y)
    with np.errstate(divide="ignore", invalid="ignore"):
        df = (vn1 + vn2) ** 2 / (vn1 ** 2 / (len(x) - 1) + vn2 ** 2 / (len(y) - 1))
        df = np.float64(1.0) if np.isnan(df) else df  # both variances 0: any df will do
        t = np.divide(np.mean(x) - np.mean(y), np.sqrt(vn1 + vn2))
    return math.nan if math.isnan(t) else t_pvalue(float(t), float(df), "two-sided")


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided interval of a proportion, k successes of n > 0:
    the beta quantiles that define it. scipy.stats.binomtest finds the same ends by root-finding
    on the binomial tails, to its solver's tolerance (2e-12)."""
    from scipy.special import betaincinv

    if not 0 <= k <= n or n < 1:
        raise ValueError(f"a proportion needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    alpha = (1 - confidence) / 2
    low = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha))
    high = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - alpha))
    return low, high
