"""Pairwise regression (``pairregr``) and the soft ensemble of predicted costs (``stack``), on the
project's copy of CSP-Minizinc-Time-2016 (tests/data/aslib, with its citation) and on small
hand-made cases: neither sees the test fold, both are reproducible from the seed, both score
between the VBS and the worst arm, and a wrong setting is one line."""

from __future__ import annotations

import json
from itertools import combinations
from typing import Any

import numpy as np
import pytest
from support import CSP_SCENARIO as CSP
from typer.testing import CliRunner

from delibctl.aslib.select import evaluate, setup
from delibctl.cli.app import app
from delibctl.registry import LEARNERS
from delibctl.selection.crossval import Auto
from delibctl.selection.learner import (
    LossLearner,
    LossScale,
    PredictsLoss,
    arm_means,
    held_out_choices,
    kfold,
)
from delibctl.selection.pairregr import PairRegression
from delibctl.selection.stack import Stack, nnls_weights, top_k

runner = CliRunner()
sklearn = pytest.importorskip("sklearn", reason="the learned selectors need scikit-learn (the 'learn' extra)")



def small_pool() -> tuple[Any, ...]:
    """Two of stack's candidates, small enough for a test."""
    return (LEARNERS.load("regression")(trees=10), LEARNERS.load("linear")(alpha=10.0, log=True))


class LossMemoriser(LossLearner):
    """Predicts, for an instance whose features it was fitted on, that instance's own losses
    (every other instance: the training means); counts lookups that hit a row no other instance
    shares (``hits``). A stack whose inner held-out predictions came from models fitted on those
    rows, or whose outer test rows were in its training set, would make it hit."""

    name = "loss-memoriser"
    hits = 0

    def __init__(self, unique: set[bytes]) -> None:
        super().__init__()
        self.unique = unique

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> PredictsLoss:
        table = {row.tobytes(): l for row, l in zip(np.nan_to_num(features), loss)}
        means, unique = loss.mean(axis=0), self.unique

        class Lookup(PredictsLoss):
            scale = LossScale(False, 0.0)

            def expected(self, x: np.ndarray) -> np.ndarray:
                keys = [r.tobytes() for r in np.nan_to_num(x)]
                LossMemoriser.hits += sum(k in table and k in unique for k in keys)
                return np.array([table.get(k, means) for k in keys], dtype=float)

            def choose(self, x: np.ndarray) -> np.ndarray:
                return np.argmin(self.expected(x), axis=1)

        return Lookup()


def test_neither_learner_sees_the_test_fold(csp: Any) -> None:
    st = setup(csp, charge_costs=False)
    keys = [r.tobytes() for r in np.nan_to_num(st.features)]
    unique = {k for k in keys if keys.count(k) == 1}
    LossMemoriser.hits = 0
    # stack: the outer folds, and the inner folds its members and k are chosen on
    linear = LEARNERS.load("linear")(alpha=10.0, log=True)
    stacked = evaluate(csp, Stack(inner=3, choices=(LossMemoriser(unique), linear)), charge_costs=False)
    nnls = evaluate(csp, Stack(inner=3, combine="nnls", choices=(LossMemoriser(unique), linear)), charge_costs=False)
    assert LossMemoriser.hits == 0 and sum(stacked.chosen.values()) == sum(nnls.chosen.values()) == 10
    # The check can fail: handed its own training rows, the memoriser finds every one.
    LossMemoriser(unique).fit(st.features, st.loss, 1).choose(st.features)
    assert LossMemoriser.hits == len(unique)
    # pairregr: an outer fold's choices are the same whatever the losses of that fold are.
    folds = kfold(len(st.loss), 5, 1)
    learner = PairRegression(trees=10)
    honest = held_out_choices(learner, st.features, st.loss, folds, 3)
    for fold in (0, 3):
        spoilt = st.loss.copy()
        spoilt[folds == fold] = np.random.default_rng(fold).permutation(spoilt[folds == fold].ravel()).reshape(-1, spoilt.shape[1])
        again = held_out_choices(learner, st.features, spoilt, folds, 3)
        assert np.array_equal(again[folds == fold], honest[folds == fold])
        assert not np.array_equal(again[folds != fold], honest[folds != fold])  # the spoilt rows do train the others


@pytest.mark.parametrize("make", [lambda: PairRegression(trees=20),
                                  lambda: Stack(inner=2, inner_trees=0, choices=small_pool()),
                                  lambda: Stack(inner=2, inner_trees=0, choices=small_pool(), combine="nnls")],
                         ids=["pairregr", "stack", "stack-nnls"])
def test_reproducible_from_the_seed_and_between_the_vbs_and_the_worst_arm(csp: Any, make: Any) -> None:
    one, two = evaluate(csp, make(), seed=3), evaluate(csp, make(), seed=3)
    assert one.selector == two.selector and one.chosen == two.chosen
    st = setup(csp)
    worst = float(st.charged.mean(axis=0).max())  # the worst arm, its features paid
    assert one.vbs < one.selector < worst


def test_the_cli_runs_both_with_their_settings_and_a_wrong_setting_is_one_line() -> None:
    args = ["aslib", "evaluate", str(CSP), "--selector", "pairregr", "--param", "trees=10", "--seed", "4", "--json"]
    first, again = runner.invoke(app, args), runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert json.loads(first.stdout)["selectors"] == json.loads(again.stdout)["selectors"]
    assert json.loads(first.stdout)["selectors"][0]["selector"] == (
        "pairregr(forest=random, max_features=0.333, nodesize=5, trees=10)")
    for name, bad, words in (("pairregr", "nodesize=0", "nodesize"), ("pairregr", "forest=tall", "forest"),
                             ("pairregr", "max_features=2.0", "max_features"), ("pairregr", "joint=maybe", "true or false"),
                             ("stack", "combine=median", "combine"), ("stack", "size=0", "size"),
                             ("stack", "sise=2", "did you mean 'size'"), ("stack", "inner=1", "inner")):
        out = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", name, "--param", bad])
        assert out.exit_code == 2 and out.stderr.count("\n") == 1, (bad, out.output)
        assert words in out.stderr and "Traceback" not in out.output, out.stderr
    listing = runner.invoke(app, ["aslib", "learners"], env={"COLUMNS": "250"})
    assert "pairregr" in listing.stdout and "combine=mean" in listing.stdout
    helped = runner.invoke(app, ["aslib", "evaluate", "--help"], env={"COLUMNS": "250"})
    assert all(name in helped.stdout for name in LEARNERS.names())  # the --selector help is the registry's


def dominance(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """60 instances, 3 arms: on the third of the feature's range where arm a is, it solves in 1 s
    and the others take 50-100 s (a second feature is noise)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([np.arange(60) / 60.0, rng.random(60)])
    region = (x[:, 0] * 3).astype(int)
    loss = rng.uniform(50.0, 100.0, size=(60, 3))
    loss[np.arange(60), region] = 1.0
    return x, loss


@pytest.mark.parametrize("joint", [True, False], ids=["joint", "per-pair"])
def test_the_pairwise_score_picks_the_arm_that_dominates(joint: bool) -> None:
    x, loss = dominance(0)
    model = PairRegression(trees=30, joint=joint).fit(x, loss, 1)
    probe = np.array([[1 / 6, 0.5], [0.5, 0.5], [5 / 6, 0.5]])  # the middle of each arm's third
    scores = model.scores(probe)
    assert model.choose(probe).tolist() == [0, 1, 2]
    assert np.array_equal(np.argmax(scores, axis=1), [0, 1, 2])
    # The score is a sum of predicted margins: the dominant arm beats each of the two others by
    # about 75 - 1 s (the losses are scaled as they are: they do not span orders of magnitude),
    # so its score is near 2 x 74, and the others' scores are below zero.
    assert not LossScale.learn(loss).log
    for row, arm in enumerate([0, 1, 2]):
        assert 100 < scores[row, arm] < 200 and (np.delete(scores[row], arm) < 0).all()
    assert np.allclose(scores.sum(axis=1), 0.0)  # every pair's margin is won by one arm, lost by the other
    # An arm never scored on the training instances is never chosen.
    unseen = np.column_stack([loss, np.full(60, np.nan)])
    assert (PairRegression(trees=10, joint=joint).fit(x, unseen, 1).choose(probe) < 3).all()


def test_the_joint_forest_grows_the_trees_of_a_forest_of_every_pairs_difference() -> None:
    """The joint default fits the k row-centred losses: a multi-output tree's criterion on them is
    the one on all k(k-1)/2 differences divided by 2k/(k-1) (impurity is the outputs' mean
    variance), so the same splits are chosen and the same scores follow, but for ties between
    equal splits of a small node, which rounding breaks either way."""
    from sklearn.ensemble import RandomForestRegressor

    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 10))
    loss = 10.0 + rng.normal(size=(200, 5)) + x[:, :5]
    model = PairRegression(trees=20, nodesize=10).fit(x, loss, 2)
    target = LossScale.learn(loss)(loss)
    k = target.shape[1]
    pairs = list(combinations(range(k), 2))
    differences = np.column_stack([target[:, i] - target[:, j] for i, j in pairs])
    explicit = RandomForestRegressor(n_estimators=20, max_features=0.333, min_samples_split=11, random_state=2,
                                     n_jobs=1).fit(x, differences)
    identical = 0
    for joint, full in zip(model.joint.estimators_, explicit.estimators_):
        a, b = joint.tree_, full.tree_
        assert (a.feature[0], a.threshold[0]) == (b.feature[0], b.threshold[0])  # the same root split
        assert b.impurity[0] == pytest.approx(a.impurity[0] * 2 * k / (k - 1))
        if np.array_equal(a.feature, b.feature) and np.array_equal(a.threshold, b.threshold):
            identical += 1
            centred = a.value[:, :, 0]
            mine = centred.sum(axis=1, keepdims=True) - k * centred  # the joint model's score per node
            theirs = np.zeros_like(mine)
            for q, (i, j) in enumerate(pairs):
                theirs[:, i] -= b.value[:, q, 0]
                theirs[:, j] += b.value[:, q, 0]
            np.testing.assert_allclose(mine, theirs, atol=1e-9)
    assert identical >= 15


def test_stack_averages_the_top_k_or_stacks_by_non_negative_least_squares() -> None:
    """Hand-made inner held-out predictions: two candidates each wrong on a different half of the
    rows, right on average (k = 2); NNLS gives the exact candidate all the weight."""
    loss = np.tile([0.0, 1.0], (8, 1))  # arm 0 is best on every row
    predictions = np.zeros((8, 2, 2))
    predictions[:, :, 1] = 1.0
    predictions[:4, 0, :] = [1.5, 1.0]  # candidate 0 wrong on rows 0-3
    predictions[4:, 1, :] = [1.5, 1.0]  # candidate 1 wrong on rows 4-7
    own = np.array([0.5, 0.5])
    weights, tried = top_k(predictions, loss, own, size=5)
    assert weights.tolist() == [0.5, 0.5] and tried == [0.5, 0.0]
    exact = predictions.copy()
    exact[:, 0, :] = loss
    assert np.allclose(nnls_weights(exact, loss, np.array([0.0, 0.5])), [1.0, 0.0], atol=1e-9)
    assert nnls_weights(-np.ones((8, 2, 2)), loss, np.array([0.3, 0.1])).tolist() == [0.0, 1.0]  # none fits: the best


def test_stack_chooses_among_autos_loss_regressors_with_autos_inner_folds(csp: Any) -> None:
    pool = Stack().pool()
    assert pool and all(isinstance(c, LossLearner) for c in pool)
    assert {c.name for c in pool} == {"regression", "linear"}
    assert [c.describe() for c in pool] == [c.describe() for c in Auto().pool() if isinstance(c, LossLearner)]
    assert "pairregr" not in {c.name for c in Auto().pool()} and "stack" not in {c.name for c in Auto().pool()}
    st = setup(csp)
    fitted = Stack(inner=3, inner_trees=0, choices=small_pool()).fit(st.features, st.charged, 3)
    inner = Auto(inner=3, inner_trees=0, choices=small_pool()).scored(st.features, st.charged, 3)
    # The candidates' inner losses are auto's, from the same folds and seeds.
    assert [m for _, m in fitted.choice.scores] == pytest.approx(list(inner.means()))
    pooled = arm_means(st.charged)
    assert fitted.model.choose(st.features).shape == (len(st.features),) and np.isfinite(pooled).all()
    with pytest.raises(ValueError, match="predicts every arm's loss"):
        Stack(choices=(LEARNERS.load("sbs")(),)).fit(st.features, st.charged, 1)
