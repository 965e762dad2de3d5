"""The selection core's learners, scored on a real ASlib scenario (issue 29).

CSP-Minizinc-Time-2016 is copied into tests/data/aslib with its citation: its VBS and SBS are
ASlib's published figures; a learner never sees its test fold; a selector worse than the single
best is reported with a negative gap; feature costs and presolved instances are charged exactly.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import CSP_SCENARIO as CSP
from typer.testing import CliRunner

from delibctl.aslib.scenario import read_scenario
from delibctl.aslib.select import evaluate, setup
from delibctl.cli.app import app
from delibctl.registry import LEARNERS
from delibctl.selection.classes import ConstantModel, SingleBest
from delibctl.selection.crossval import Auto, InnerScores, resized
from delibctl.selection.ensemble import Ensemble, ranked_learners, select, vote
from delibctl.selection.learner import Learner, Model, kfold

runner = CliRunner()
sklearn = pytest.importorskip("sklearn", reason="the learned selectors need scikit-learn (the 'learn' extra)")



def test_the_published_vbs_and_sbs_of_csp_minizinc_are_reproduced(csp: Any) -> None:
    result = evaluate(csp, SingleBest())
    assert round(result.vbs, 3) == 2061.802 and round(result.sbs, 3) == 3372.451
    assert result.sbs_name == "LCG-Glucose-UC-free"
    assert result.costs_charged and result.steps == ("base",)
    # The sbs learner computes no features, so it pays none: it is the training folds' SBS.
    assert result.selector == pytest.approx(result.sbs_folds) and result.gap_closed < 0


class Memoriser(Learner):
    """Cheats if it can: for an instance whose features it was fitted on, the arm best there.
    Counts the lookups that hit a row no other instance shares (``hits``)."""

    name = "memoriser"
    hits = 0

    def __init__(self, unique: set[bytes]) -> None:
        super().__init__()
        self.unique = unique

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        table = {row.tobytes(): int(np.argmin(l)) for row, l in zip(np.nan_to_num(features), loss)}
        fallback, unique = int(np.argmin(loss.mean(axis=0))), self.unique

        class Lookup(Model):
            def choose(self, x: np.ndarray) -> np.ndarray:
                keys = [r.tobytes() for r in np.nan_to_num(x)]
                Memoriser.hits += sum(k in table and k in unique for k in keys)
                return np.array([table.get(k, fallback) for k in keys], dtype=np.int64)

        return Lookup()


def test_a_learner_never_sees_the_instances_it_is_tested_on(csp: Any) -> None:
    """The memoriser would find a test instance's own row if it leaked into its training set;
    scored fairly it never does, in the outer folds or in auto's inner folds (rows shared by
    several instances, such as those whose feature step crashed, do not count)."""
    st = setup(csp, charge_costs=False)
    keys = [r.tobytes() for r in np.nan_to_num(st.features)]
    unique = {k for k in keys if keys.count(k) == 1}
    assert len(unique) >= 85
    Memoriser.hits = 0
    evaluate(csp, Memoriser(unique), charge_costs=False)
    evaluate(csp, Auto(inner=3, choices=(Memoriser(unique), SingleBest())), charge_costs=False)
    evaluate(csp, Ensemble(inner=3, choices=(Memoriser(unique), SingleBest(), LEARNERS.load("bins")())),
             charge_costs=False)
    assert Memoriser.hits == 0
    # Handed the test instances, the memoriser finds every one and scores the VBS there.
    everything = Memoriser(unique).fit(st.features, st.loss, 1)
    chosen = everything.choose(st.features)
    rows = np.array([k in unique for k in keys])
    assert Memoriser.hits == len(unique)
    np.testing.assert_allclose(st.loss[np.arange(len(keys)), chosen][rows], st.loss.min(axis=1)[rows])


class Worst(Learner):
    name = "worst"

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        return ConstantModel(int(np.argmax(loss.mean(axis=0))))


def test_a_selector_worse_than_the_sbs_has_a_negative_gap(csp: Any) -> None:
    result = evaluate(csp, Worst())
    assert result.gap_closed is not None and result.gap_closed < -1.0
    assert result.gap_closed == pytest.approx((result.sbs - result.selector) / (result.sbs - result.vbs))
    LEARNERS.register("worst", Worst)
    try:
        out = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "worst", "--json"]).stdout)
    finally:
        LEARNERS.unregister("worst")
    assert out["selectors"][0]["gap_closed"] == pytest.approx(result.gap_closed)


def test_feature_costs_are_charged_to_selectors_and_never_to_the_baselines(csp: Any) -> None:
    st = setup(csp)
    cost = np.nan_to_num(csp.step_costs[:, 0])
    assert (st.charged >= st.loss - 1e-9).all()
    solved = st.loss < 12000.0
    fits = solved & (st.loss + cost[:, None] <= 1200.0)
    np.testing.assert_allclose(st.charged[fits], (st.loss + cost[:, None])[fits])
    assert (st.charged[solved & ~fits] == 12000.0).all()
    charged, free = evaluate(csp, LEARNERS.load("bins")()), evaluate(csp, LEARNERS.load("bins")(), charge_costs=False)
    assert (charged.vbs, charged.sbs) == (free.vbs, free.sbs)
    assert charged.selector > free.selector and not free.costs_charged


def test_every_learner_finds_the_feature_that_decides_the_solver(tmp_path: Path) -> None:
    from tests.test_aslib import perfect_feature_scenario

    sc = read_scenario(perfect_feature_scenario(tmp_path))
    for name in LEARNERS.names():
        if name in ("sbs", "auto", "ensemble", "stack"):  # the inner-CV learners: their own tests (stack's: test_aslib_learners)
            continue
        result = evaluate(sc, LEARNERS.load(name)())
        assert result.gap_closed is not None and result.gap_closed >= 0.9, (name, result.gap_closed)


def test_auto_chooses_inside_the_training_data_and_says_what(csp: Any) -> None:
    a = evaluate(csp, Auto(inner=3, choices=(LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("svm")(C=10.0))),
                 seed=3)
    b = evaluate(csp, Auto(inner=3, choices=(LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("svm")(C=10.0))),
                 seed=3)
    assert a.selector == b.selector and sum(a.chosen.values()) == 10  # one choice per outer fold, reproducible
    assert set(a.chosen) <= {"bins(bins=3)", "sbs", "svm(C=10.0, weighted=True)"}
    again = evaluate(csp, Auto(inner=3, repeats=2, choices=(LEARNERS.load("bins")(), SingleBest())), seed=3)
    assert sum(again.chosen.values()) == 10 and again.selector_name == "auto(inner=3, repeats=2)"
    with pytest.raises(ValueError, match="repeats"):
        Auto(repeats=0)
    folds = kfold(90, 3, 3)
    assert sorted(np.bincount(folds)) == [30, 30, 30] and not np.array_equal(folds, kfold(90, 3, 4))


def test_repetitions_have_their_own_seeds_and_jobs_change_nothing(csp: Any) -> None:
    learner = LEARNERS.load("regression")(trees=20)
    one = evaluate(csp, learner, repetitions=2, seed=5)
    assert len(one.selector_runs) == 2 and one.selector == pytest.approx(np.mean(one.selector_runs))
    two = evaluate(csp, learner, repetitions=2, seed=5, jobs=2)
    assert one.selector_runs == two.selector_runs


def test_presolved_instances_cost_the_steps_until_the_one_that_solved_them(tmp_path: Path) -> None:
    from tests.test_aslib import perfect_feature_scenario

    directory = perfect_feature_scenario(tmp_path)
    desc = (directory / "description.txt").read_text() + (
        "feature_steps:\n  Pre:\n    provides: [f1]\n  Basic:\n    provides: [f2]\n    requires: [Pre]\n")
    (directory / "description.txt").write_text(desc.replace("f2]", "F2]") if False else desc)
    head = "@RELATION C\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE Pre NUMERIC\n@ATTRIBUTE Basic NUMERIC\n@DATA\n"
    (directory / "feature_costs.arff").write_text(head + "".join(f"i{i},1,0.25,0.5\n" for i in range(40)))
    status = head.replace("Pre NUMERIC", "Pre {ok,presolved,crash}").replace("Basic NUMERIC", "Basic {ok,presolved,crash}")
    (directory / "feature_runstatus.arff").write_text(
        status + "".join(f"i{i},1,{'presolved' if i == 0 else 'ok'},ok\n" for i in range(40)))
    sc = read_scenario(directory)
    st = setup(sc, steps=("Basic",))  # Basic requires Pre: both computed and charged
    assert st.steps == ("Pre", "Basic") and st.presolved == 1
    assert (st.charged[0] == 0.25).all()  # solved by Pre: only its cost
    np.testing.assert_allclose(st.charged[2], [1.0 + 0.75, 100.0])  # A solves i2 in 1 s, plus both steps
    assert setup(sc, steps=("Pre",)).features.shape[1] == 1


def test_a_missing_scikit_learn_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sklearn", None)
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "regression"])
    assert result.exit_code == 2
    assert result.stderr.strip().count("\n") == 0 and "delibctl[learn]" in result.stderr
    ok = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "bins", "--json"])  # needs nothing new
    assert ok.exit_code == 0, ok.output


def test_the_json_names_every_figure(csp: Any) -> None:
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "bins", "--selector", "sbs",
                                 "--repetitions", "2", "--seed", "7", "--json"])
    out = json.loads(result.stdout)
    for key in ("scenario", "vbs", "sbs", "sbs_algorithm", "sbs_folds", "feature_steps", "feature_costs_charged",
                "presolved_instances", "cv_repetitions", "repetitions", "seed", "instances", "algorithms"):
        assert key in out, key
    assert out["seed"] == 7 and out["repetitions"] == 2
    assert [s["selector"] for s in out["selectors"]] == ["bins(bins=3)", "sbs"]
    for s in out["selectors"]:
        assert set(s) >= {"score", "scores", "sd", "gap_closed", "gap_closed_folds", "auto_chose"}


def test_param_sets_a_learners_setting_and_a_wrong_one_is_one_line() -> None:
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "regression", "--param", "trees=7",
                                 "--param", "max_features=sqrt", "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["selectors"][0]["selector"] == (
        "regression(forest=extra, max_features=sqrt, min_samples_leaf=1, trees=7)")
    for bad, words in ((["--param", "tres=7"], ("did you mean 'trees'",)), (["--param", "trees=x"], ("expected a whole number",)),
                       (["--param", "trees"], ("KEY=VALUE",)), (["--param", "joint=maybe"], ("true or false",))):
        out = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "regression", *bad])
        assert out.exit_code == 2 and out.stderr.count("\n") == 1, out.output
        assert all(w in out.stderr for w in words), out.stderr
    # A fraction where the default is a rule's name (sqrt) reaches the forest as the number; it
    # used to reach scikit-learn as the text '0.5', which it refused.
    fraction = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "regression", "--param", "trees=7",
                                   "--param", "max_features=0.5", "--param", "scale=raw", "--json"])
    assert fraction.exit_code == 0, fraction.output
    assert json.loads(fraction.stdout)["selectors"][0]["selector"] == (
        "regression(forest=extra, max_features=0.5, min_samples_leaf=1, scale=raw, trees=7)")
    # Each caught before any fit, in one line naming the setting as --param names it (a sweep of
    # every learner's settings found these reaching scikit-learn, a traceback, or, for C=inf, a
    # solver that never finished).
    for name, bad, words in (("regression", "max_features=half", "fraction in (0, 1]"),
                             ("regression", "max_features=1.5", "(0, 1]"), ("regression", "scale=loglog", "auto, log, raw"),
                             ("regression", "trees=1.5", "trees: expected a whole number"),
                             ("regression", "min_samples_leaf=0", "min_samples_leaf: must be a whole number of at least 1"),
                             ("classification", "trees=0", "trees: must be a whole number of at least 1"),
                             ("classification", "forest=tall", "forest: unknown 'tall'"),
                             ("pairwise", "max_features=2", "max_features: must be in (0, 1]"),
                             ("pairwise", "max_features=x", "expected a number or one of sqrt, log2"),
                             ("pairregr", "nodesize=1.5", "nodesize: expected a whole number"),
                             ("linear", "alpha=x", "alpha: expected a number, got 'x'"),
                             ("linear", "alpha=inf", "alpha: must be a finite number"),
                             ("svm", "gamma=nan", "gamma: must be a finite number above 0")):
        out = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", name, "--param", bad])
        assert out.exit_code == 2 and out.stderr.count("\n") == 1 and words in out.stderr, (bad, out.output)
        assert "Traceback" not in out.output
    # A selector's name in a result says every setting that made it: auto's forests' inner and
    # refit sizes too (they were left out, so inner_trees=100 printed as the default did).
    for name in ("auto", "ensemble", "stack"):
        assert "trees" not in LEARNERS.load(name).from_params({}).describe()
        shown = LEARNERS.load(name).from_params({"inner_trees": "100", "refit_trees": "300"}).describe()
        assert "inner_trees=100" in shown and "refit_trees=300" in shown, shown
    with pytest.raises(ValueError, match="inner_trees: must be a whole number of at least 0"):
        LEARNERS.load("ensemble").from_params({"inner_trees": "-1"})
    # Checked on the learner, not through a fit: were it let through, the solver would not end.
    with pytest.raises(ValueError, match="C: must be a finite number above 0"):
        LEARNERS.load("svm").from_params({"C": "inf"})
    # A name where the default is a number (pairwise's 0.5) is taken as the name.
    assert LEARNERS.load("pairwise").from_params({"max_features": "sqrt"}).max_features == "sqrt"
    assert LEARNERS.load("pairregr").from_params({"max_features": "log2"}).max_features == "log2"
    listing = runner.invoke(app, ["aslib", "learners"], env={"COLUMNS": "200"})
    assert listing.exit_code == 0 and "min_samples_leaf=10" in listing.stdout and "<class" not in listing.stdout


def test_ensemble_votes_its_top_learners_and_chooses_how_many_inside_the_training_data(csp: Any) -> None:
    """k is chosen on the inner folds' held-out choices: three learners each wrong on a
    different third vote right everywhere (k = 3); one learner right everywhere stands alone."""
    loss = np.tile([0.0, 1.0], (9, 1))  # arm 0 is best on every row
    wrong = np.zeros((9, 3), dtype=np.int64)
    for c in range(3):
        wrong[3 * c:3 * c + 3, c] = 1
    pool = (LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("svm")())
    top, tried = select(InnerScores(pool, wrong, loss), size=5)
    assert top == [0, 1, 2] and tried[-1] == 0.0 and min(tried[:2]) > 0
    alone = np.column_stack([np.zeros(9, dtype=np.int64), wrong[:, 1], wrong[:, 2]])
    assert select(InnerScores(pool, alone, loss), size=5)[0] == [0]
    # One member per learner: a second setting of the same learner is not another voter.
    twins = (LEARNERS.load("svm")(C=1.0), LEARNERS.load("svm")(C=10.0), SingleBest())
    assert ranked_learners(InnerScores(twins, wrong, loss)) == [0, 2]
    # A tie goes to the first (best-ranked) member's arm.
    assert vote(np.array([[1, 0]]), np.ones(2), 2, np.zeros(2)).tolist() == [1]
    # On the scenario: k = 1 is auto, fold by fold; the record names the voters.
    pool3 = (LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("partition")())
    one = evaluate(csp, Ensemble(inner=3, size=1, choices=pool3), seed=3)
    auto = evaluate(csp, Auto(inner=3, choices=pool3), seed=3)
    assert one.selector == auto.selector and sum(one.chosen.values()) == 10
    st = setup(csp)
    voted = Ensemble(inner=3, choices=pool3).fit(st.features, st.charged, 3)
    assert set(voted.choice.chosen.split(" + ")) <= {"bins", "sbs", "partition"}
    assert len(voted.choice.scores) == 3
    with pytest.raises(ValueError, match="size"):
        Ensemble(size=0)


def test_auto_cross_validates_forests_smaller_and_the_svm_grid_is_c_by_gamma() -> None:
    forest = LEARNERS.load("regression")(trees=100)
    assert resized(forest, 25).params["trees"] == 25 and resized(forest, 0) is forest
    svm = LEARNERS.load("svm")()
    assert resized(svm, 25) is svm
    grid = LEARNERS.load("svm").grid
    assert {(g["C"], g["gamma"]) for g in grid} == {(c, g) for c in (1.0, 10.0, 100.0) for g in (0.3, 1.0, 3.0)}
    listing = runner.invoke(app, ["aslib", "learners"], env={"COLUMNS": "200"})
    assert listing.exit_code == 0 and "ensemble" in listing.stdout


def test_svm_gamma_one_is_scikit_learns_scale(csp: Any) -> None:
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import FunctionTransformer, StandardScaler
    from sklearn.svm import SVC

    from delibctl.selection.forests import signed_log
    from delibctl.selection.learner import arm_means, lowest

    st = setup(csp, charge_costs=False)
    complete = np.isfinite(st.loss).all(axis=1)
    x, y = np.nan_to_num(st.features[complete]), st.loss[complete]
    model = LEARNERS.load("svm")(weighted=False).fit(x, y, 1)
    best = lowest(np.log10(1 + y), arm_means(y))  # ties (all timed out) to the better pooled mean
    arms, label = np.unique(best, return_inverse=True)
    reference = make_pipeline(FunctionTransformer(signed_log), StandardScaler(), SVC(C=1.0, gamma="scale"))
    reference.fit(x, label)
    assert np.array_equal(model.choose(x), arms[reference.predict(x)])
    narrow = LEARNERS.load("svm")(gamma=3.0, weighted=False).fit(x, y, 1)
    assert not np.array_equal(narrow.choose(x), model.choose(x))  # the width is used


def test_auto_pick_1se_takes_the_earliest_candidate_within_one_standard_error(csp: Any) -> None:
    """Hand-computed: 8 rows, arm 0 costs 0 and arm 1 costs 10 (row 7: the other way round, 4).
    The last candidate is best (arm 0 everywhere: mean 0.5). The first is wrong on row 0 (+10)
    and right on row 7 where the best is wrong (-4): its paired difference has mean 0.75 and standard error
    1.41, so it is within one SE and is picked. The second is wrong on two rows (mean +2.5,
    SE 1.64): outside."""
    loss = np.tile([0.0, 10.0], (8, 1))
    loss[7] = [4.0, 0.0]
    best = np.zeros(8, dtype=np.int64)
    near = best.copy()
    near[0], near[7] = 1, 1
    far = best.copy()
    far[:2] = 1
    pool = (LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("svm")())
    assert InnerScores(pool, np.column_stack([near, far, best]), loss).within_one_se() == 0
    assert InnerScores(pool, np.column_stack([far, near, best]), loss).within_one_se() == 1
    assert InnerScores(pool, np.column_stack([far, far, best]), loss).within_one_se() == 2
    # On the scenario: one choice per outer fold, named, and never worse inside than `best` allows.
    pool3 = (LEARNERS.load("bins")(), SingleBest(), LEARNERS.load("partition")())
    picked = evaluate(csp, Auto(inner=3, choices=pool3, pick="1se"), seed=3)
    assert sum(picked.chosen.values()) == 10 and picked.selector_name == "auto(inner=3, pick=1se)"
    st = setup(csp)
    model = Auto(inner=3, choices=pool3, pick="1se").fit(st.features, st.charged, 3)
    inner = Auto(inner=3, choices=pool3).scored(st.features, st.charged, 3)
    assert model.choice.chosen == pool3[inner.within_one_se()].describe()
    with pytest.raises(ValueError, match="pick"):
        Auto(pick="median")
