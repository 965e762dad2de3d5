"""Deliberative coordination (section III): process profiles, the learning rule, the selection
rules and the coordinator's fallbacks."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination import rules
from delibctl.coordination.profiles import EMPTY, ProcessProfile, ProfileTable
from delibctl.coordination.selectors import (
    RULES,
    SELECTOR_NAMES,
    Choice,
    Coordinator,
    FixedSelector,
    RandomSelector,
    SelectionRule,
)
from delibctl.deliberation import build_processes
from delibctl.trial import run_trial

ARMS = (
    ("binary", 10.0),
    ("qualitative", 20.0), ("qualitative", 30.0), ("qualitative", 40.0),
    ("quantitative", 40.0), ("quantitative", 70.0), ("quantitative", 100.0),
)
DEFAULT_ARM = ("quantitative", 100.0)
errors = st.floats(min_value=0.0, max_value=10.0, allow_nan=False, allow_infinity=False)


def rng() -> np.random.Generator:
    return seeding.rng(0, 0)


# -- the learning rule -----------------------------------------------------------------------


def test_first_sample_sets_q_then_recency_weighted_average():
    p = EMPTY.updated(0.4, 0.1)
    assert (p.q, p.count) == (0.4, 1)  # not 0.1 * 0.4: an unbiased start
    p = p.updated(0.2, 0.1)
    assert p.q == pytest.approx(0.4 + 0.1 * (0.2 - 0.4)) and p.count == 2
    p = p.updated(1.0, 0.5)
    assert p.q == pytest.approx(0.38 + 0.5 * (1.0 - 0.38)) and p.count == 3


@given(st.lists(errors, min_size=1, max_size=40), st.floats(min_value=0.01, max_value=1.0))
def test_q_is_the_exponential_recency_weighted_average(samples, alpha):
    table = ProfileTable()
    for e in samples:
        table.learn(3, "qualitative", 30.0, e, alpha)
    p = table.get((3, "qualitative", 30.0))
    n = len(samples)
    expected = (1 - alpha) ** (n - 1) * samples[0] + sum(
        alpha * (1 - alpha) ** (n - 1 - k) * e for k, e in enumerate(samples[1:], start=1)
    )
    assert p.count == n
    assert p.q == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert min(samples) - 1e-12 <= p.q <= max(samples) + 1e-12


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -0.1])
def test_nan_inf_or_negative_errors_never_enter_a_profile(bad):
    with pytest.raises(ValueError, match="finite non-negative"):
        EMPTY.updated(bad, 0.1)
    with pytest.raises(ValueError):
        ProcessProfile(0.3, 4).updated(bad, 0.1)
    table = ProfileTable()
    table.learn(1, "binary", 10.0, 0.3, 0.1)
    before = table.copy()
    pooled = table.pooled(("binary", 10.0))
    with pytest.raises(ValueError):
        table.learn(1, "binary", 10.0, bad, 0.1)
    with pytest.raises(ValueError):
        table.learn(2, "binary", 10.0, bad, 0.1)  # not even as a new entry
    assert table == before and len(table) == 1
    assert table.pooled(("binary", 10.0)) == pooled


def test_pooled_profile_is_the_count_weighted_mean_over_classes():
    table = ProfileTable()
    for e in (0.2, 0.2, 0.2):
        table.learn(0, "binary", 10.0, e, 0.1)  # Q 0.2, n 3
    table.learn(5, "binary", 10.0, 0.6, 0.1)  # Q 0.6, n 1
    table.learn(5, "quantitative", 40.0, 0.05, 0.1)
    pooled = table.pooled(("binary", 10.0))
    assert pooled.count == 4 and pooled.q == pytest.approx((0.2 * 3 + 0.6) / 4)
    assert table.pooled(("qualitative", 20.0)) == EMPTY
    table.learn(7, "binary", 10.0, 1.0, 0.1)  # the pooled cache follows new learning
    assert table.pooled(("binary", 10.0)).count == 5


def test_table_copy_equality_and_order():
    table = ProfileTable()
    table.learn(2, "qualitative", 20.0, 0.1, 0.1)
    table.learn(1, "binary", 10.0, 0.3, 0.1)
    copy = table.copy()
    assert copy == table and len(copy) == 2
    copy.learn(1, "binary", 10.0, 0.9, 0.1)
    assert copy != table and table.get((1, "binary", 10.0)).q == 0.3
    assert [k for k, _ in table] == [(1, "binary", 10.0), (2, "qualitative", 20.0)]
    table.learn_all([(1, "binary", 10.0, 0.9)], 0.1)
    assert table == copy


# -- the selection rules on hand-made tables -------------------------------------------------


TABLE = {
    ("binary", 10.0): 0.50,
    ("qualitative", 20.0): 0.20,
    ("qualitative", 40.0): 0.12,
    ("quantitative", 40.0): 0.15,
    ("quantitative", 100.0): 0.05,
}


def test_best_quality_is_the_least_expected_error():
    assert rules.best_quality(TABLE) == ("quantitative", 100.0)


def test_best_quality_ties_go_to_the_cheaper_budget_then_process_order():
    assert rules.best_quality({("quantitative", 100.0): 0.1, ("qualitative", 40.0): 0.1}) == ("qualitative", 40.0)
    assert rules.best_quality({("quantitative", 40.0): 0.1, ("qualitative", 40.0): 0.1}) == ("qualitative", 40.0)
    tied = {a: 0.2 for a in ARMS}
    assert rules.best_quality(tied) == ("binary", 10.0)
    with pytest.raises(ValueError):
        rules.best_quality({})


def test_best_by_deadline():
    assert rules.best_by_deadline(TABLE, math.inf) == ("quantitative", 100.0)
    assert rules.best_by_deadline(TABLE, 99.999) == ("qualitative", 40.0)
    assert rules.best_by_deadline(TABLE, 40.0) == ("qualitative", 40.0)  # t' <= t: inclusive
    assert rules.best_by_deadline(TABLE, 39.0) == ("qualitative", 20.0)
    assert rules.best_by_deadline(TABLE, 10.0) == ("binary", 10.0)
    assert rules.best_by_deadline(TABLE, 9.99) is None  # nothing is ready in time
    assert rules.best_by_deadline({}, 100.0) is None


def test_fastest_reaching_a_quality():
    assert rules.fastest_reaching(TABLE, 1.0) == ("binary", 10.0)
    assert rules.fastest_reaching(TABLE, 0.20) == ("qualitative", 20.0)  # q <= k: inclusive
    assert rules.fastest_reaching(TABLE, 0.19) == ("qualitative", 40.0)  # 40 ms: 0.12 beats 0.15
    assert rules.fastest_reaching(TABLE, 0.05) == ("quantitative", 100.0)
    assert rules.fastest_reaching(TABLE, 0.049) is None  # no arm is that good
    assert rules.fastest_reaching({}, 1.0) is None
    same = {("quantitative", 40.0): 0.1, ("qualitative", 40.0): 0.1}
    assert rules.fastest_reaching(same, 0.1) == ("qualitative", 40.0)


def test_cheapest_near_best():
    assert rules.cheapest_near_best(TABLE, 0.0) == ("quantitative", 100.0)
    assert rules.cheapest_near_best(TABLE, 0.07) == ("qualitative", 40.0)  # 0.12 <= 0.05 + 0.07
    assert rules.cheapest_near_best(TABLE, 0.069) == ("quantitative", 100.0)
    # Both 40 ms arms are within 0.10 of the best: the one with the lower Q.
    assert rules.cheapest_near_best(TABLE, 0.10) == ("qualitative", 40.0)
    assert rules.cheapest_near_best(TABLE, 0.15) == ("qualitative", 20.0)
    assert rules.cheapest_near_best(TABLE, 0.45) == ("binary", 10.0)
    assert rules.cheapest_near_best({("quantitative", 70.0): 0.1, ("binary", 10.0): 0.1}, 0.0) == ("binary", 10.0)
    with pytest.raises(ValueError):
        rules.cheapest_near_best({}, 0.1)


@given(st.dictionaries(st.sampled_from(ARMS), errors, min_size=1), st.floats(0.0, 1.0), st.floats(0.0, 200.0))
def test_rules_pick_from_the_table_and_honour_their_bounds(table, tolerance, deadline):
    best = min(table.values())
    assert table[rules.best_quality(table)] == best
    chosen = rules.cheapest_near_best(table, tolerance)
    assert table[chosen] <= best + tolerance + 1e-12
    assert all(a[1] >= chosen[1] for a, q in table.items() if q <= best + tolerance)
    ready = rules.best_by_deadline(table, deadline)
    if ready is None:
        assert all(a[1] > deadline for a in table)
    else:
        assert ready[1] <= deadline + 1e-9
        assert table[ready] == min(q for a, q in table.items() if a[1] <= deadline + 1e-9)
    fast = rules.fastest_reaching(table, tolerance)
    if fast is None:
        assert best > tolerance
    else:
        assert table[fast] <= tolerance
        assert all(a[1] >= fast[1] for a, q in table.items() if q <= tolerance)


# -- the coordinator -------------------------------------------------------------------------


def coordinator(table: ProfileTable, rule: SelectionRule | None = None, **kw) -> Coordinator:
    return Coordinator(table, ARMS, rule or SelectionRule(), default=DEFAULT_ARM, **kw)


def test_with_nothing_learnt_the_default_arm_is_used():
    choice = coordinator(ProfileTable()).choose(4, rng())
    assert choice == Choice("quantitative", 100.0, "default") and not choice.exploration
    assert choice.arm == DEFAULT_ARM


def test_class_profiles_decide_when_known():
    table = ProfileTable()
    table.learn(4, "binary", 10.0, 0.01, 0.1)
    table.learn(4, "quantitative", 100.0, 0.30, 0.1)
    choice = coordinator(table, SelectionRule("best")).choose(4, rng())
    assert choice == Choice("binary", 10.0, "class")


def test_unknown_class_falls_back_to_pooled_profiles():
    table = ProfileTable()
    table.learn(1, "qualitative", 30.0, 0.05, 0.1)
    table.learn(2, "qualitative", 30.0, 0.07, 0.1)
    table.learn(2, "binary", 10.0, 0.50, 0.1)
    choice = coordinator(table, SelectionRule("best")).choose(9, rng())
    assert choice == Choice("qualitative", 30.0, "pooled")
    tab, source = coordinator(table).table(9)
    assert tab == {("qualitative", 30.0): pytest.approx(0.06), ("binary", 10.0): 0.5}
    assert set(source.values()) == {"pooled"}


def test_class_and_pooled_mix_per_arm_and_source_names_the_winner():
    table = ProfileTable()
    table.learn(3, "binary", 10.0, 0.40, 0.1)  # known in class 3, poor
    table.learn(8, "quantitative", 40.0, 0.02, 0.1)  # known only elsewhere, good
    c = coordinator(table, SelectionRule("best"))
    _, source = c.table(3)
    assert source == {("binary", 10.0): "class", ("quantitative", 40.0): "pooled"}
    assert c.choose(3, rng()) == Choice("quantitative", 40.0, "pooled")
    table.learn(3, "quantitative", 40.0, 0.9, 0.1)  # now class 3 knows better
    assert c.choose(3, rng()) == Choice("binary", 10.0, "class")


def test_min_count_decides_when_a_class_profile_is_trusted():
    table = ProfileTable()
    table.learn(3, "binary", 10.0, 0.01, 0.1)  # one sample in class 3
    for e in (0.5, 0.5, 0.5):
        table.learn(6, "binary", 10.0, e, 0.1)
    c = coordinator(table, SelectionRule("best"), min_count=2)
    tab, source = c.table(3)
    assert source[("binary", 10.0)] == "pooled"
    assert tab[("binary", 10.0)] == pytest.approx((0.01 + 1.5) / 4)
    table.learn(3, "binary", 10.0, 0.01, 0.1)
    assert c.choose(3, rng()).source == "class"


def test_each_rule_in_the_coordinator():
    table = ProfileTable()
    for arm, q in TABLE.items():
        table.learn(0, *arm, q, 0.1)
    assert coordinator(table, SelectionRule("best")).choose(0, rng()).arm == ("quantitative", 100.0)
    assert coordinator(table, SelectionRule("tolerance", tolerance=0.07)).choose(0, rng()).arm == ("qualitative", 40.0)
    assert coordinator(table, SelectionRule("tolerance", tolerance=0.0)).choose(0, rng()).arm == ("quantitative", 100.0)
    assert coordinator(table, SelectionRule("deadline", deadline_ms=45.0)).choose(0, rng()).arm == ("qualitative", 40.0)
    assert coordinator(table, SelectionRule("quality", quality=0.16)).choose(0, rng()).arm == ("qualitative", 40.0)
    assert set(RULES) == {"tolerance", "best", "deadline", "quality"}


def test_deadline_and_quality_rules_fall_back_when_nothing_qualifies():
    table = ProfileTable()
    table.learn(0, "qualitative", 40.0, 0.3, 0.1)
    table.learn(0, "quantitative", 70.0, 0.1, 0.1)
    # Nothing known is ready in 10 ms: the cheapest arm known.
    choice = coordinator(table, SelectionRule("deadline", deadline_ms=10.0)).choose(0, rng())
    assert choice == Choice("qualitative", 40.0, "class")
    # No arm reaches 1 cm: the best there is.
    choice = coordinator(table, SelectionRule("quality", quality=0.01)).choose(0, rng())
    assert choice == Choice("quantitative", 70.0, "class")


def test_exploration():
    table = ProfileTable()
    table.learn(0, "binary", 10.0, 0.01, 0.1)
    g = rng()
    picks = [coordinator(table, epsilon=1.0).choose(0, g) for _ in range(300)]
    assert all(c.exploration and c.source == "explore" and c.arm in ARMS for c in picks)
    assert {c.arm for c in picks} == set(ARMS)
    # With epsilon 0 the choice is greedy and draws nothing from the trial's stream.
    g1, g2 = rng(), rng()
    assert coordinator(table).choose(0, g1) == Choice("binary", 10.0, "class")
    assert g1.random() == g2.random()


# -- the controls ----------------------------------------------------------------------------


def test_the_coordinators_propensities_are_its_epsilon_greedy_probabilities():
    profiles = ProfileTable({(0, "binary", 10.0): ProcessProfile(0.9, 5), (0, "quantitative", 100.0): ProcessProfile(0.1, 5)})
    arms = (("binary", 10.0), ("quantitative", 100.0))
    coordinator = Coordinator(profiles, arms, SelectionRule("best"), epsilon=0.2, default=arms[-1])
    g = rng()
    picks = [coordinator.choose(0, g) for _ in range(4000)]
    for arm, p in ((arms[1], 0.8 + 0.2 / 2), (arms[0], 0.2 / 2)):
        share = sum(c.arm == arm for c in picks) / len(picks)
        assert share == pytest.approx(p, abs=0.02)
        assert {round(c.propensity, 12) for c in picks if c.arm == arm} == {round(p, 12)}
    assert Coordinator(profiles, arms, SelectionRule("best"), default=arms[-1]).choose(0, g).propensity == 1.0


def test_fixed_and_random_selectors():
    assert FixedSelector("qualitative", 30.0).choose(5, rng()) == Choice("qualitative", 30.0, "fixed")
    g = rng()
    picks = Counter(RandomSelector(ARMS).choose(0, g) for _ in range(6000))
    by_process = Counter()
    for c, n in picks.items():
        assert c.source == "random" and c.arm in ARMS
        by_process[c.process] += n
    # A process first, uniformly; then one of its budgets.
    for name in ("binary", "qualitative", "quantitative"):
        assert by_process[name] / 6000 == pytest.approx(1 / 3, abs=0.03)
    assert picks[Choice("binary", 10.0, "random", propensity=1 / 3)] / 6000 == pytest.approx(1 / 3, abs=0.03)
    assert picks[Choice("qualitative", 20.0, "random", propensity=1 / 9)] / 6000 == pytest.approx(1 / 9, abs=0.02)
    # Each choice says the probability it had: what off-policy evaluation weighs by.
    assert sum(c.propensity for c in picks) == pytest.approx(1.0)
    assert set(SELECTOR_NAMES) >= {"coordinated", "binary", "qualitative", "quantitative", "random", "oracle", "perfect"}


def test_a_learning_trial_learns_exactly_its_samples():
    processes = build_processes(DEFAULT)
    table = ProfileTable()
    c = coordinator(table)
    alpha = DEFAULT.learning.alpha
    replay = ProfileTable()
    total = 0
    for i in range(6):
        result = run_trial(DEFAULT, seeding.trial_seed(61, 0, i), c, processes, learner=(table, alpha))
        replay.learn_all([(s.problem_class, s.process, s.budget_ms, s.error) for s in result.samples], alpha)
        total += len(result.samples)
        assert {cy.source for cy in result.cycles} <= {"default", "class", "pooled"}
    assert table == replay
    assert sum(p.count for _, p in table) == total
    assert all(math.isfinite(p.q) and p.q >= 0 for _, p in table)
