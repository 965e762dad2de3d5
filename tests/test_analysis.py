"""The statistics behind Figures 10-12 agree with scipy.stats and with hand computations."""

import math

import numpy as np
import pytest
from scipy import stats

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl import seeding
from delibctl.experiments.analysis import (
    PERCENT,
    TrialRow,
    beats_verdict,
    comparisons,
    MIN_RUNS,
    experiment1_rms,
    holds_of,
    mean_interval,
    not_worse_verdict,
    one_sided_paired_test,
    paired_test,
    reachability_ceiling,
    summarise,
    virtual_best,
)
from delibctl.experiments.claims import claims


def test_mean_interval_matches_scipy_t_interval():
    x = [55.0, 61.0, 58.0, 70.0, 64.0, 49.0, 66.0]
    iv = mean_interval(x)
    low, high = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert iv.mean == pytest.approx(np.mean(x))
    assert (iv.low, iv.high) == pytest.approx((low, high))
    # Known value: mean 60.43, half-width t(0.975, 6) * s / sqrt(7) = 2.4469 * 7.0 / 2.6458
    assert iv.high - iv.mean == pytest.approx(2.446912 * np.std(x, ddof=1) / math.sqrt(7), rel=1e-5)


def test_mean_interval_is_bit_for_bit_scipys_t_interval():
    """The fast path must give scipy's exact floats (reports and their JSON stay the same)."""
    rng = np.random.default_rng(30)
    for n in (2, 3, 5, 20, 137):
        for scale in (1e-3, 1.0, 40.0, 1e6):
            x = list(rng.normal(50.0, scale, size=n))
            for confidence in (0.9, 0.95, 0.99):
                iv = mean_interval(x, confidence)
                m = float(np.asarray(x).mean())
                low, high = stats.t.interval(confidence, n - 1, loc=m, scale=stats.sem(x))
                assert (iv.low, iv.high) == (float(low), float(high)), (n, scale, confidence)


def test_constant_values_give_zero_width_interval():
    iv = mean_interval([3.0, 3.0, 3.0])
    assert iv.low == iv.mean == iv.high == 3.0


def test_paired_test_matches_scipy():
    a, b = [1.0, 2.0, 3.5, 4.0], [1.5, 2.1, 3.0, 5.0]
    assert paired_test(a, b) == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert paired_test(a, a) == 1.0


def test_intervals_are_clipped_to_what_can_happen():
    # Two runs: t(0.975, 1) = 12.7, so the raw interval of 90% and 100% reaches past 100%.
    iv = mean_interval([90.0, 100.0], bounds=PERCENT)
    raw = stats.t.interval(0.95, 1, loc=95.0, scale=stats.sem([90.0, 100.0]))
    assert raw[1] > 100 and raw[0] < 90
    assert (iv.mean, iv.low, iv.high) == (95.0, pytest.approx(raw[0]), 100.0)
    times = mean_interval([0.0, 10.0], bounds=(0.0, math.inf))
    assert times.low == 0.0 and times.high == pytest.approx(5.0 + 12.7062 * 5.0, rel=1e-4)
    assert mean_interval([42.0], bounds=PERCENT) == mean_interval([42.0])  # one run: zero width
    assert mean_interval([42.0]).low == mean_interval([42.0]).high == 42.0


def _row(run, i, outcome, ms=0.0, *, touched=None, goal_bound=None, reachable=None, replicate=0):
    return TrialRow(run, i, 100 * run + i, outcome, ms, touched, goal_bound, reachable, replicate)


def test_summary_outcome_measures():
    # Run 0: 4 trials, run 1: 4 trials. Goal-bound trials: 0, 1 of each run.
    spec = [  # (outcome, goal_bound, reachable)
        [("intercepted", True, True), ("goal", True, True), ("intercepted", False, True), ("stopped", False, False)],
        [("goal", True, False), ("goal", True, True), ("intercepted", False, True), ("stopped", False, False)],
    ]
    rows = {"quantitative": [_row(r, i, o, 500.0, touched=o == "intercepted", goal_bound=g, reachable=reach)
                             for r, run in enumerate(spec) for i, (o, g, reach) in enumerate(run)]}
    s = summarise(rows)["quantitative"]
    assert s.interceptions.mean == 37.5 and s.per_run_interceptions == {(0, 0): 50.0, (0, 1): 25.0}
    assert s.reasoning_ms.mean == 50_000.0  # 500 ms x 100 trials
    assert s.goals == 3 and s.goals_per_100.mean == 37.5
    # goal-bound: run 0 intercepted 1 of 2, run 1 none of 2
    assert s.goal_bound_trials == 4 and s.goal_bound_interceptions.mean == 25.0
    # failures: goal(r), stopped(u), goal(u), goal(r), stopped(u): 3 of 5 out of reach
    assert s.failures == 5 and s.out_of_reach_share == pytest.approx(3 / 5)
    assert s.as_dict()["out_of_reach_share_of_failures"] == pytest.approx(0.6)
    assert "physical_limit_share_of_failures" not in s.as_dict()
    ceiling = reachability_ceiling(rows)
    assert ceiling.source == "quantitative" and ceiling.per_run == {(0, 0): 75.0, (0, 1): 50.0}


def test_facts_the_store_did_not_record_are_not_invented():
    rows = {"perfect": [_row(r, i, "goal" if i else "intercepted") for r in range(2) for i in range(3)],
            "binary": [_row(r, i, "goal", reachable=True, goal_bound=True) for r in range(2) for i in range(3)]}
    s = summarise(rows)
    assert s["perfect"].goal_bound_interceptions is None and s["perfect"].goal_bound_trials is None
    assert s["perfect"].out_of_reach_share is None and s["perfect"].failures == 4
    d = s["perfect"].as_dict()
    assert d["goal_bound_interceptions_pct"] is None and d["out_of_reach_share_of_failures"] is None
    assert s["binary"].out_of_reach_share == 0.0  # recorded: every failure was within reach
    # perfect does not record reachability: the ceiling is read from the next selector that does
    assert reachability_ceiling(rows).source == "binary"
    assert reachability_ceiling({"perfect": rows["perfect"]}) is None


def test_runs_are_keyed_by_replicate_and_run():
    rows = {"random": [_row(r, 0, "intercepted", replicate=k) for k in (1, 2) for r in range(2)]}
    s = summarise(rows)["random"]
    assert s.runs == 4 and set(s.per_run_interceptions) == {(1, 0), (1, 1), (2, 0), (2, 1)}


def test_comparisons_report_time_ratio_and_difference():
    rows = {
        "coordinated": [TrialRow(r, 0, r, "intercepted", 100.0) for r in range(3)],
        "quantitative": [TrialRow(r, 0, r, "intercepted" if r else "goal", 400.0) for r in range(3)],
    }
    c = comparisons(summarise(rows))["quantitative"]
    assert c["time_ratio"] == pytest.approx(0.25)
    assert c["interceptions_diff_pct"] == pytest.approx(100 - 200 / 3)


def test_one_sided_paired_test_matches_scipy_with_a_ratio_and_a_margin():
    a, b = [50.0, 61.0, 58.0, 70.0], [48.0, 55.0, 60.0, 62.0]
    assert one_sided_paired_test(a, b, "greater") == pytest.approx(stats.ttest_rel(a, b, alternative="greater").pvalue)
    half = [x * 0.5 for x in b]
    assert one_sided_paired_test(a, b, "less", ratio=0.5) == pytest.approx(
        stats.ttest_rel(a, half, alternative="less").pvalue)
    minus5 = [x - 5.0 for x in b]
    assert one_sided_paired_test(a, b, "less", margin=-5.0) == pytest.approx(
        stats.ttest_rel(a, minus5, alternative="less").pvalue)
    assert math.isnan(one_sided_paired_test([1.0], [0.0], "greater"))
    assert one_sided_paired_test([3.0, 4.0], [1.0, 2.0], "greater") == 0.0  # no spread, on the claimed side
    assert one_sided_paired_test([1.0, 2.0], [1.0, 2.0], "greater") == 1.0  # no spread, a tie
    with pytest.raises(ValueError):
        one_sided_paired_test(a, b, "two-sided")


def test_verdicts():
    assert beats_verdict(0.01, 3.0, 20) == "holds"
    assert beats_verdict(0.3, 3.0, 20) == "higher, not significant"
    assert beats_verdict(0.3, 3.0, 20, not_significant="highest, not significant") == "highest, not significant"
    assert beats_verdict(0.7, -3.0, 20) == "fails"
    assert beats_verdict(1.0, 0.0, 20) == "fails"
    assert beats_verdict(math.nan, 3.0, 20).startswith("not tested")
    assert not_worse_verdict(0.2, False, 20) == "holds"  # on the claimed side, not significantly worse
    assert not_worse_verdict(0.2, True, 20) == "not rejected (20 runs)"  # short of it, not significantly
    assert not_worse_verdict(0.01, True, 20) == "fails (significantly worse)"
    assert not_worse_verdict(0.2, False, MIN_RUNS) == "holds"


def test_too_few_runs_are_never_a_verdict_that_holds():
    """Below MIN_RUNS paired runs no test is judged, whatever its p-value: not even a clear one."""
    assert MIN_RUNS == 5
    for runs in range(MIN_RUNS):
        assert beats_verdict(0.001, 3.0, runs) == f"too few runs ({runs})"
        assert not_worse_verdict(0.3, True, runs) == f"too few runs ({runs})"
        assert not_worse_verdict(0.001, True, runs) == f"too few runs ({runs})"
    assert holds_of("too few runs (2)") is None and holds_of("not tested (fewer than 2 paired runs)") is None
    assert holds_of("not rejected (20 runs)") is False and holds_of("holds") is True


WIN = [70.0, 72.0, 68.0, 75.0, 71.0, 69.0]
BASE = [50.0, 55.0, 49.0, 52.0, 54.0, 51.0]


def _selector(name, per_run, ms=100.0):
    return [_row(r, i, "intercepted" if i < round(v) else "goal", ms) for r, v in enumerate(per_run) for i in range(100)]


def _claims(**per_run):
    ms = per_run.pop("ms", {})
    rows = {n: _selector(n, v, ms.get(n, 100.0)) for n, v in per_run.items()}
    return {c["claim"]: c for c in claims(summarise(rows), reachability_ceiling(rows), [])}


def test_claims_a_clear_win_a_tie_a_significant_loss_and_a_non_significant_gain():
    noisy = [53.0, 50.0, 60.0, 46.0, 56.0, 52.0]  # 1 point above BASE on average, with spread
    got = _claims(coordinated=WIN, binary=BASE, random=WIN, quantitative=[v + 10 for v in WIN])
    win, tie = got["coordinated beats always-binary"], got["coordinated beats random selection"]
    assert (win["verdict"], win["holds"], win["estimate"]) == ("holds", True, pytest.approx(19.0))
    assert win["p"] < 0.001 and win["unit"] == "points"
    assert (tie["verdict"], tie["holds"], tie["estimate"]) == ("fails", False, 0.0)
    loss = got["coordinated is not significantly worse than always-quantitative in interceptions"]
    assert (loss["verdict"], loss["holds"]) == ("fails (significantly worse)", False) and loss["p"] < 0.05
    highest = got["coordinated has the highest interceptions of the paper's selectors"]
    assert highest["verdict"] == "fails (quantitative is higher)" and highest["holds"] is False
    gain = _claims(coordinated=noisy, binary=BASE)["coordinated beats always-binary"]
    assert gain["verdict"] == "higher, not significant" and gain["holds"] is False
    assert gain["estimate"] > 0 and gain["p"] >= 0.05
    assert gain["p"] == pytest.approx(stats.ttest_rel(noisy, BASE, alternative="greater").pvalue)
    lead = _claims(coordinated=noisy, binary=BASE, random=BASE)["coordinated has the highest interceptions of the paper's selectors"]
    assert lead["verdict"] == "highest, not significant"
    assert _claims(coordinated=WIN, binary=BASE)["coordinated has the highest interceptions of the paper's selectors"][
        "verdict"] == "holds"


def test_claim_on_reasoning_time_and_on_perfect():
    q_ms = [1000.0 + 50 * k for k in range(6)]
    rows = {"coordinated": [_row(r, 0, "intercepted", 0.4 * q) for r, q in enumerate(q_ms)],
            "quantitative": [_row(r, 0, "intercepted", q) for r, q in enumerate(q_ms)]}
    time = {c["claim"]: c for c in claims(summarise(rows), None, [])}[
        "coordinated's reasoning time is at most 50% of always-quantitative's"]
    assert time["verdict"] == "holds" and time["estimate"] == pytest.approx(0.4)
    near = [0.5 * q + (30 if r % 2 else -40) for r, q in enumerate(q_ms)]  # ratio just under 0.5, noisy
    rows["coordinated"] = [_row(r, 0, "intercepted", m) for r, m in enumerate(near)]
    time = {c["claim"]: c for c in claims(summarise(rows), None, [])}[
        "coordinated's reasoning time is at most 50% of always-quantitative's"]
    assert time["estimate"] < 0.5 and time["p"] >= 0.05 and time["verdict"] == "at most 50%, not significant"
    # Perfect against the ceiling: reachable on 80 of 100 trials per run, perfect intercepts ~78.
    perfect = [78.0, 77.0, 79.0, 78.0, 76.0, 80.0]
    rows = {"coordinated": _selector("c", [v * 0.95 for v in perfect]),
            "perfect": [_row(r, i, "intercepted" if i < v else "goal", reachable=i < 80)
                        for r, v in enumerate(perfect) for i in range(100)]}
    got = {c["claim"]: c for c in claims(summarise(rows), reachability_ceiling(rows), [])}
    within = got["perfect is within 5 points of the reachability ceiling"]
    assert within["verdict"] == "holds" and within["estimate"] == pytest.approx(-2.0)
    assert got["coordinated reaches at least 90% of perfect's interceptions"]["verdict"] == "holds"
    far = {"perfect": [_row(r, i, "intercepted" if i < v - 20 else "goal", reachable=i < 80)
                       for r, v in enumerate(perfect) for i in range(100)]}
    got = {c["claim"]: c for c in claims(summarise(far), reachability_ceiling(far), [])}
    assert got["perfect is within 5 points of the reachability ceiling"]["verdict"] == "fails (significantly worse)"
    unrecorded = {"perfect": _selector("p", perfect)}
    got = {c["claim"]: c for c in claims(summarise(unrecorded), reachability_ceiling(unrecorded), [])}
    assert got["perfect is within 5 points of the reachability ceiling"]["holds"] is None


def test_a_not_worse_claim_on_two_runs_says_too_few_runs():
    """``reproduce --quick``'s case: 2 runs, coordinated at 0.78 of perfect against a 0.9
    threshold, not significantly (p 0.09): the claim was "holds" for want of evidence against."""
    got = _claims(coordinated=[66.0, 82.0], perfect=[90.0, 100.0], quantitative=[66.0, 82.0], binary=[60.0, 70.0])
    near = got["coordinated reaches at least 90% of perfect's interceptions"]
    assert near["estimate"] == pytest.approx(148 / 190) and near["p"] == pytest.approx(
        stats.ttest_rel([66.0, 82.0], [81.0, 90.0], alternative="less").pvalue) and near["p"] >= 0.05
    assert (near["verdict"], near["holds"]) == ("too few runs (2)", None)
    assert "falls short" in near["evidence"] and "holds" not in near["evidence"]
    # Every claim on the runs says so, whichever way its estimate points.
    for claim in ("coordinated is not significantly worse than always-quantitative in interceptions",
                  "coordinated beats always-binary", "coordinated has the highest interceptions of the paper's selectors"):
        assert (got[claim]["verdict"], got[claim]["holds"]) == ("too few runs (2)", None), claim
    behind = _claims(coordinated=[66.0, 82.0], quantitative=[90.0, 100.0])
    assert behind["coordinated has the highest interceptions of the paper's selectors"]["verdict"] == "too few runs (2)"
    ms = [_row(r, 0, "intercepted", 400.0) for r in range(2)]
    time = {c["claim"]: c for c in claims(summarise({"coordinated": ms, "quantitative": [
        _row(r, 0, "intercepted", 1000.0) for r in range(2)]}), None, [])}
    assert time["coordinated's reasoning time is at most 50% of always-quantitative's"]["verdict"] == "too few runs (2)"


def test_a_not_worse_claim_short_of_its_mark_is_not_rejected_not_held():
    """20 runs, coordinated 0.5 points below quantitative, p 0.35: no evidence against the claim,
    and none for it either."""
    quantitative = [60.0] * 20
    coordinated = [60.0 + (5 if r % 2 else -6) for r in range(20)]
    got = _claims(coordinated=coordinated, quantitative=quantitative)[
        "coordinated is not significantly worse than always-quantitative in interceptions"]
    assert got["estimate"] == pytest.approx(-0.5) and got["p"] == pytest.approx(
        stats.ttest_rel(coordinated, quantitative, alternative="less").pvalue) and 0.05 <= got["p"] < 0.5
    assert (got["verdict"], got["holds"]) == ("not rejected (20 runs)", False)
    assert "falls short of the claim, not significantly" in got["evidence"]
    # The same spread on the claimed side holds.
    above = _claims(coordinated=[60.0 + (6 if r % 2 else -5) for r in range(20)], quantitative=quantitative)[
        "coordinated is not significantly worse than always-quantitative in interceptions"]
    assert (above["verdict"], above["holds"]) == ("holds", True) and "falls short" not in above["evidence"]


def test_replicate_seeds_are_their_own_streams():
    seeds = [seeding.replicate_seed(1, k) for k in (1, 2, 3)]
    assert len(set(seeds)) == 3 and all(0 <= s < 2**63 for s in seeds)
    assert seeds == [seeding.replicate_seed(1, k) for k in (1, 2, 3)]  # deterministic
    assert seeding.replicate_seed(2, 1) not in seeds
    assert 1 not in seeds  # replicate 1 is not the group seed's own study
    with pytest.raises(ValueError):
        seeding.replicate_seed(1, 0)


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


def _arm(hits_per_run):
    """Rows of an arm whose trial i of run r is intercepted exactly when i is in hits_per_run[r]."""
    return [_row(r, i, "intercepted" if i in hits else "goal") for r, hits in enumerate(hits_per_run) for i in range(10)]


def test_the_virtual_best_intercepts_a_trial_if_any_arm_did_and_the_sbs_is_the_best_arm_on_average():
    runs = 6
    a = _arm([{0, 1, 2, 3, 4}] * runs)  # 50% every run
    b = _arm([{3, 4, 5, 6}] * runs)  # 40%, partly other trials
    c = _arm([set()] * runs)
    vb = virtual_best({"a": a, "b": b, "c": c, "coordinated": a}, ["a", "b", "c", "missing"])
    assert vb.arms == ("a", "b", "c") and vb.sbs == "a"
    assert vb.sbs_pct.mean == pytest.approx(50.0)
    assert vb.vbs_pct.mean == pytest.approx(70.0)  # trials 0-6 of 10
    assert vb.gap_closed(60.0) == pytest.approx(0.5) and vb.gap_closed(50.0) == 0.0
    assert virtual_best({"a": a}, ["a", "b"]) is None  # one arm: no selection to speak of
    # A run's VBS counts only the trials every arm played (an unfinished arm is not a miss).
    short = [r for r in b if r.trial_index < 5]
    assert virtual_best({"a": a, "b": short}, ["a", "b"]).vbs_pct.mean == pytest.approx(100.0)


def test_the_coordinator_is_tested_against_the_sbs_and_the_share_of_the_gap_it_closes():
    runs = 8
    sbs = _arm([{0, 1, 2, 3, 4}] * runs)  # 50%
    other = _arm([{5, 6, 7, 8, 9}] * runs)  # 50%: together every trial (VBS 100%)
    rows = {"sbs": sbs, "other": other}

    def got(coordinated_hits):
        rows["coordinated"] = _arm(coordinated_hits)
        vb = virtual_best(rows, ["sbs", "other"])
        return {c["claim"].split(" (")[0]: c for c in claims(summarise(rows), None, [], vb)}

    ahead = got([{0, 1, 2, 3, 4, 5, 6, 7} if r % 2 else {0, 1, 2, 3, 4, 5, 6} for r in range(runs)])  # 75%
    beats = ahead["coordinated beats the single best fixed arm"]
    assert (beats["verdict"], beats["estimate"]) == ("holds", pytest.approx(25.0))
    gap = next(c for k, c in ahead.items() if k.startswith("coordinated closes at least 20%"))
    assert gap["verdict"] == "holds" and gap["estimate"] == pytest.approx(0.5) and gap["unit"] == "share"
    # 55%: ahead of the SBS but by less than 20% of the 50-point gap (60% would be needed).
    short = got([{0, 1, 2, 3, 4, 5} if r % 2 else {0, 1, 2, 3, 4} for r in range(runs)])
    gap = next(c for k, c in short.items() if k.startswith("coordinated closes at least 20%"))
    assert gap["estimate"] == pytest.approx(0.1) and gap["verdict"] == "fails"
    assert short["coordinated beats the single best fixed arm"]["verdict"] == "holds"
    behind = got([{0, 1, 2, 3} for _ in range(runs)])  # 40%, every run
    assert behind["coordinated is not significantly worse than the single best fixed arm"]["verdict"] == (
        "fails (significantly worse)")
    assert behind["coordinated beats the single best fixed arm"]["verdict"] == "fails"
