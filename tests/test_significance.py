"""The study's significance tests without scipy.stats give scipy.stats' own floats (the t-tests
bit for bit, so a report and its JSON stay as they were) and the exact Clopper-Pearson interval;
and computing a study's statistics no longer imports scipy.stats (about a second of start-up)."""

import itertools
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from delibctl.experiments.significance import clopper_pearson, one_sample_t_test, t_pvalue, welch_test


def _samples(seed: int):
    """Shapes the studies produce: few runs and many, shares near 0 and 100, times, ties."""
    rng = np.random.default_rng(seed)
    for n in (2, 3, 5, 10, 20, 137):
        for loc, scale in ((0.0, 1.0), (50.0, 12.0), (95.0, 3.0), (1e4, 1e-3), (-3.0, 40.0)):
            yield rng.normal(loc, scale, size=n)
        yield np.round(rng.normal(60.0, 10.0, size=n))  # percentages of few trials: ties


@pytest.mark.filterwarnings("ignore:Precision loss occurred")
def test_the_one_sample_and_paired_t_test_are_bit_for_bit_scipys():
    checked = 0
    for d in _samples(29):
        for alternative in ("two-sided", "less", "greater"):
            want = float(stats.ttest_1samp(d, 0.0, alternative=alternative).pvalue)
            assert one_sample_t_test(d, alternative) == want, (len(d), d[:3], alternative)
            checked += 1
    a, b = np.array([50.0, 61.0, 58.0, 70.0, 66.0]), np.array([48.0, 55.0, 60.0, 62.0, 61.5])
    assert one_sample_t_test(a - b, "greater") == float(stats.ttest_rel(a, b, alternative="greater").pvalue)
    assert checked == 108


@pytest.mark.filterwarnings("ignore:Precision loss occurred")  # scipy's, on a sample of nearly equal values
def test_welch_is_bit_for_bit_scipys():
    pairs = list(_samples(30))
    for x, y in itertools.pairwise(pairs):
        assert welch_test(x, y) == float(stats.ttest_ind(x, y, equal_var=False).pvalue), (len(x), len(y))
    # Both without spread but different means: scipy's df is undefined (taken as 1), t infinite.
    assert welch_test([1.0, 1.0], [2.0, 2.0, 2.0]) == float(stats.ttest_ind([1.0, 1.0], [2.0, 2.0, 2.0],
                                                                              equal_var=False).pvalue) == 0.0


def test_undefined_and_wrong_input():
    assert math.isnan(one_sample_t_test([0.0, 0.0]))  # 0 / 0, as scipy's nan
    with pytest.raises(ValueError, match="at least 2"):
        one_sample_t_test([1.0])
    with pytest.raises(ValueError, match="2 values a side"):
        welch_test([1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="alternative"):
        t_pvalue(1.0, 3.0, "both")
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(5, 4)


def test_clopper_pearson_is_the_exact_interval_scipy_finds():
    for n in (1, 2, 7, 30, 100, 1000):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            low, high = clopper_pearson(k, n)
            ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
            # scipy finds the ends by root-finding to 2e-12; these are the beta quantiles themselves
            assert low == pytest.approx(ci.low, abs=1e-11) and high == pytest.approx(ci.high, abs=1e-11), (k, n)
            # what makes them exact: each end leaves 2.5% in the binomial tail beyond it
            if k > 0:
                assert stats.binom.sf(k - 1, n, low) == pytest.approx(0.025, rel=1e-9)
            if k < n:
                assert stats.binom.cdf(k, n, high) == pytest.approx(0.025, rel=1e-9)
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0


def test_a_study_summary_and_its_report_do_not_import_scipy_stats() -> None:
    """A summary's tests, intervals and comparisons, in a fresh interpreter."""
    code = (
        "import sys\n"
        "from delibctl.experiments.analysis import TrialRow, summarise, comparisons, one_sided_paired_test, paired_test\n"
        "from delibctl.experiments.comparison import compare_rows\n"
        "from delibctl.experiments.subjects import _binomial\n"
        "rows = {s: [TrialRow(r, i, 10 * r + i, 'intercepted' if (r + i + k) % 3 else 'goal', 5.0 * i + k)\n"
        "            for r in range(4) for i in range(5)] for k, s in enumerate(('coordinated', 'binary'))}\n"
        "comparisons(summarise(rows)); compare_rows(rows['coordinated'], rows['binary'])\n"
        "paired_test([1, 2, 4], [2, 2, 2]); one_sided_paired_test([1, 2, 4], [0, 1, 1], 'greater'); _binomial(3, 7)\n"
        "import delibctl.report.build\n"
        "print('scipy.stats' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
