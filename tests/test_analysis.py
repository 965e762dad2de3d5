"""The statistics behind Figures 10-12 agree with scipy.stats and with hand computations."""

import math

import numpy as np
import pytest
from scipy import stats

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.experiments.analysis import (
    TrialRow,
    comparisons,
    experiment1_rms,
    mean_interval,
    paired_test,
    summarise,
)


def test_mean_interval_matches_scipy_t_interval():
    x = [55.0, 61.0, 58.0, 70.0, 64.0, 49.0, 66.0]
    iv = mean_interval(x)
    low, high = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert iv.mean == pytest.approx(np.mean(x))
    assert (iv.low, iv.high) == pytest.approx((low, high))
    # Known value: mean 60.43, half-width t(0.975, 6) * s / sqrt(7) = 2.4469 * 7.0 / 2.6458
    assert iv.high - iv.mean == pytest.approx(2.446912 * np.std(x, ddof=1) / math.sqrt(7), rel=1e-5)


def test_constant_values_give_zero_width_interval():
    iv = mean_interval([3.0, 3.0, 3.0])
    assert iv.low == iv.mean == iv.high == 3.0


def test_paired_test_matches_scipy():
    a, b = [1.0, 2.0, 3.5, 4.0], [1.5, 2.1, 3.0, 5.0]
    assert paired_test(a, b) == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert paired_test(a, a) == 1.0


def test_summary_success_time_goals_and_physical_share():
    rows = {
        "quantitative": [TrialRow(r, i, 10 * r + i, "intercepted" if i % 2 else "goal", 500.0) for r in range(2) for i in range(4)],
        "perfect": [TrialRow(r, i, 10 * r + i, "intercepted" if i != 0 else "goal", 0.0) for r in range(2) for i in range(4)],
    }
    s = summarise(rows)["quantitative"]
    assert s.success.mean == 50.0
    assert s.reasoning_ms.mean == 50_000.0  # 500 ms x 100 trials
    assert s.goals == 4
    # failures on seeds 0, 2, 10, 12; perfect failed on 0 and 10 -> half are physical limits
    assert s.physical_share == 0.5


def test_comparisons_report_time_ratio_and_difference():
    rows = {
        "coordinated": [TrialRow(r, 0, r, "intercepted", 100.0) for r in range(3)],
        "quantitative": [TrialRow(r, 0, r, "intercepted" if r else "goal", 400.0) for r in range(3)],
    }
    c = comparisons(summarise(rows))["quantitative"]
    assert c["time_ratio"] == pytest.approx(0.25)
    assert c["success_diff_pct"] == pytest.approx(100 - 200 / 3)


def test_experiment1_rms_on_held_out_errors_with_a_floor():
    validation = [(0, "binary", 10.0, 0.0), (0, "binary", 10.0, 2.0), (1, "binary", 10.0, 4.0)]
    early = ProfileTable({(0, "binary", 10.0): ProcessProfile(3.0, 1)})  # class 1 unseen: pooled 3.0
    late = ProfileTable({(0, "binary", 10.0): ProcessProfile(1.0, 9), (1, "binary", 10.0): ProcessProfile(4.0, 3)})
    first, second = experiment1_rms(validation, {("binary", 30): early, ("binary", 60): late})
    assert first.block == 1 and first.trials_done == 30
    assert first.rms == pytest.approx(math.sqrt((9 + 1 + 1) / 3))
    assert second.block == 2 and second.rms == pytest.approx(math.sqrt((1 + 1 + 0) / 3))
    # floor: class 0 errors 0 and 2 about 1, class 1 exactly its mean
    assert first.floor == second.floor == pytest.approx(math.sqrt(2 / 3))


def test_experiment1_checkpoints_are_numbered_in_order_of_trials_done_per_process():
    """Early checkpoints (1, 3 trials) and blocks (30) are checkpoints 1, 2, 3 of their run."""
    validation = [(0, "binary", 10.0, 1.0), (0, "quantitative", 100.0, 0.5)]
    table = ProfileTable({(0, "binary", 10.0): ProcessProfile(1.0, 1), (0, "quantitative", 100.0): ProcessProfile(0.5, 1)})
    snaps = {("binary", 30): table, ("binary", 1): table, ("binary", 3): table, ("quantitative", 30): table}
    got = [(b.process, b.block, b.trials_done) for b in experiment1_rms(validation, snaps)]
    assert got == [("binary", 1, 1), ("binary", 2, 3), ("binary", 3, 30), ("quantitative", 1, 30)]
