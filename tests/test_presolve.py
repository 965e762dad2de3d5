"""Pre-solving schedules (issue 29, item 2's option): one algorithm run for a short budget ahead
of the selector, scored as the OASC validator scores schedules, chosen on the training folds only.

The reference scorer below walks a schedule entry by entry from the scenario's raw runs, as the
OASC 2017 validator does (Lindauer, van Rijn and Kotthoff, AIJ 2019; its validator is a modified
version of AutoFolio's ``validate_runtime``): each entry adds the time it used, the first entry that
solves the instance within its budget and the cutoff ends it, and an instance not solved within
the cutoff costs PAR10. The code under test computes the same from loss matrices.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import CSP_SCENARIO as CSP
from typer.testing import CliRunner

from delibctl.aslib.scenario import Scenario, read_scenario
from delibctl.aslib.select import Setup, _fold_task, evaluate, setup, used_steps
from delibctl.cli.app import app
from delibctl.selection import presolve
from delibctl.selection.classes import ConstantModel, SingleBest
from delibctl.selection.crossval import Auto
from delibctl.selection.learner import Learner, Model, kfold
from delibctl.selection.presolve import NONE, Presolver

runner = CliRunner()


def raw_runs(sc: Scenario) -> dict[tuple[int, int], tuple[float, bool]]:
    """(instance, algorithm) -> (runtime, ok), from algorithm_runs.arff as read."""
    return {(int(i), int(a)): (float(v), bool(ok))
            for i, a, v, ok in zip(sc.run_instance, sc.run_algorithm, sc.run_values[:, 0], sc.run_ok)}


def oasc_time(sc: Scenario, runs: dict[tuple[int, int], tuple[float, bool]], instance: int,
              schedule: list[Any]) -> float:
    """The OASC validator's score of one instance's schedule: entries are (algorithm, budget)
    pairs, the string "features" (the default steps, in description order), or an algorithm index
    alone (the rest of the cutoff). From the raw runs: one run per instance and algorithm."""
    cutoff = sc.cutoff_time
    assert cutoff is not None
    used = 0.0
    for entry in schedule:
        if entry == "features":
            solved = False
            for step in used_steps(sc):
                s = sc.feature_steps.index(step)
                cost = sc.step_costs[instance, s] if sc.step_costs is not None else 0.0
                used += 0.0 if math.isnan(cost) else float(cost)
                if sc.presolved is not None and sc.presolved[instance, s]:
                    solved = True
                    break
        else:
            algorithm, budget = entry if isinstance(entry, tuple) else (entry, math.inf)
            time, ok = runs[instance, algorithm]
            time = time if ok and np.isfinite(time) else 10 * cutoff  # a failed run: PAR10, as aslib_scenario reads it
            used += min(time, budget)
            solved = ok and time <= budget
        if solved and used <= cutoff:
            return used
        if used >= cutoff:
            return 10 * cutoff
    return 10 * cutoff  # the schedule ended unsolved: a timeout


def test_a_schedule_is_scored_as_the_oasc_validator_scores_it(csp: Any) -> None:
    assert len(set(zip(csp.run_instance, csp.run_algorithm))) == len(csp.run_instance)  # one run per pair
    st = setup(csp, presolve=0.1)
    assert st.budgets == pytest.approx([1.2, 3.0, 6.0, 12.0, 30.0, 60.0, 120.0])  # up to a tenth of 1200 s
    runs = raw_runs(csp)
    rng = np.random.default_rng(7)
    chosen = rng.integers(0, len(csp.algorithms), size=len(csp.instances))
    n = len(csp.instances)
    for algorithm in (0, 5, 11):
        for b, budget in enumerate(st.budgets):
            pre = Presolver(algorithm, budget)
            ours = presolve.schedule_loss(st.loss, st.after[b], st.charged, chosen, pre)
            theirs = [oasc_time(csp, runs, i, [(algorithm, budget), "features", int(chosen[i])]) for i in range(n)]
            np.testing.assert_allclose(ours, theirs, rtol=1e-12, err_msg=pre.name(csp.algorithms))
            # a selector that computes no features (the SBS): the pre-solver, then the algorithm
            plain = presolve.schedule_loss(st.loss, st.after_plain[b], st.loss, chosen, pre)
            theirs = [oasc_time(csp, runs, i, [(algorithm, budget), int(chosen[i])]) for i in range(n)]
            np.testing.assert_allclose(plain, theirs, rtol=1e-12)
    # no pre-solver: the features, then the algorithm (the charged loss of the selector alone)
    alone = presolve.schedule_loss(st.loss, st.charged, st.charged, chosen, NONE)
    np.testing.assert_allclose(alone, [oasc_time(csp, runs, i, ["features", int(chosen[i])]) for i in range(n)])


def test_a_pre_solver_saves_the_features_restarts_its_algorithm_and_counts_a_spent_budget(tmp_path: Path) -> None:
    """On the tiny scenario: A solves even instances in 1 s, B odd ones in 2 s; the features cost
    0.25 + 0.5 s, and the first step solves i1. A ahead for 1.25 s solves an even instance in 1 s
    (no feature cost); on an odd one the budget is spent: 1.25 + 0.75 + 2 s with B, with A again
    (restarted) a timeout, and on i1 1.25 + 0.25 s. Every instance as the reference scores it."""
    from tests.test_aslib import perfect_feature_scenario

    directory = perfect_feature_scenario(tmp_path)
    (directory / "description.txt").write_text((directory / "description.txt").read_text()
                                               + "feature_steps:\n  Pre:\n    provides: [f1]\n  Basic:\n    provides: [f2]\n")
    head = "@RELATION C\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE Pre NUMERIC\n@ATTRIBUTE Basic NUMERIC\n@DATA\n"
    (directory / "feature_costs.arff").write_text(head + "".join(f"i{i},1,0.25,0.5\n" for i in range(40)))
    status = head.replace("Pre NUMERIC", "Pre {ok,presolved}").replace("Basic NUMERIC", "Basic {ok,presolved}")
    (directory / "feature_runstatus.arff").write_text(  # the first step solves i1
        status + "".join(f"i{i},1,{'presolved' if i == 1 else 'ok'},ok\n" for i in range(40)))
    sc = read_scenario(directory)
    st = setup(sc, presolve=0.5)  # budgets 0.05 .. 5 s of the 10 s cutoff
    b = 4
    budget = st.budgets[b]
    assert budget == pytest.approx(1.25)
    pre = Presolver(0, budget)  # A
    rows = np.array([2, 3])  # an even instance, an odd one
    cost_b = presolve.schedule_loss(st.loss[rows], st.after[b][rows], st.charged[rows], np.array([1, 1]), pre)
    assert cost_b == pytest.approx([1.0, 1.25 + 0.75 + 2.0])
    cost_a = presolve.schedule_loss(st.loss[rows], st.after[b][rows], st.charged[rows], np.array([0, 0]), pre)
    assert cost_a == pytest.approx([1.0, 100.0])  # A times out on odd instances: PAR10 of the 10 s cutoff
    # i1, which the first feature step solves: the spent budget and that step, whatever is chosen
    one = presolve.schedule_loss(st.loss[[1]], st.after[b][[1]], st.charged[[1]], np.array([0]), pre)
    assert one == pytest.approx([1.25 + 0.25])
    runs = raw_runs(sc)
    for i in range(40):
        for arm in (0, 1):
            ours = presolve.schedule_loss(st.loss[[i]], st.after[b][[i]], st.charged[[i]], np.array([arm]), pre)
            assert ours == pytest.approx([oasc_time(sc, runs, i, [(0, budget), "features", arm])]), (i, arm)


def test_no_pre_solver_unless_it_pays_and_ties_go_to_the_least() -> None:
    # two algorithms, four rows; the selector is right everywhere: nothing to repair
    loss = np.array([[1.0, 5.0], [5.0, 1.0], [1.0, 5.0], [5.0, 1.0]])
    plain = loss + 1.0  # 1 s of features
    afters = (plain + 0.5, plain + 2.0)
    right = np.array([0, 1, 0, 1])
    assert presolve.choose(loss, afters, plain, (0.5, 2.0), right)[0] == NONE
    # the selector is wrong on the first two rows: A for 2 s solves the first at 1 s, repairing it
    wrong = np.array([1, 0, 0, 1])
    pre, mean = presolve.choose(loss, afters, plain, (0.5, 2.0), wrong)
    assert pre == Presolver(0, 2.0)
    assert mean == pytest.approx(np.mean([1.0, 5.0 + 1 + 2, 1.0, 1.0 + 1 + 2]))
    # two pre-solvers equally good: the smaller budget, then the earlier algorithm
    same = (plain + 0.5, plain + 0.5)
    assert presolve.choose(loss, same, plain, (1.0, 2.0), wrong)[0] == Presolver(0, 1.0)


def test_the_pre_solver_is_chosen_on_the_training_folds_only(csp: Any) -> None:
    """Whatever the test fold's runs say, the fold's pre-solver is the same; changing the
    training folds' runs changes it (so the check can fail)."""
    st = setup(csp, presolve=0.1)
    fold_of = csp.folds[min(csp.folds)]
    test = fold_of == 1
    base = _fold_task((Fixed(), st, fold_of, 1, 3))

    def altered(rows: np.ndarray, algorithm: int) -> Setup:
        loss, after = st.loss.copy(), [a.copy() for a in st.after_plain]
        loss[rows, algorithm] = 0.5  # solved in half a second
        return Setup(st.features, loss, st.charged, st.steps, st.charges, st.presolved, st.cost, st.budgets,
                     st.after, tuple(after), st.presolve_pick, st.presolve_entries)

    other = (base.pre.algorithm or 0) + 1
    assert _fold_task((Fixed(), altered(test, other), fold_of, 1, 3)).pre == base.pre
    moved = _fold_task((Fixed(), altered(~test, other), fold_of, 1, 3)).pre
    assert moved == Presolver(other, st.budgets[0])


class Fixed(Learner):
    """Always the first algorithm, computing no features: a selector the runs cannot move."""

    name = "fixed"
    uses_features = False

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        return ConstantModel(0)


def test_auto_searches_the_pre_solver_on_its_own_inner_held_out_choices(csp: Any) -> None:
    """auto's model carries the chosen candidate's inner held-out arms on its training rows: for
    the single best, the best of the other inner folds, row by row."""
    st = setup(csp)
    model = Auto(inner=3, choices=(SingleBest(),)).fit(st.features, st.charged, 4)
    assert model.held_out is not None
    folds = kfold(len(st.loss), 3, 4)
    expected = np.empty(len(st.loss), dtype=np.int64)
    for f in range(3):
        expected[folds == f] = int(np.argmin(st.charged[folds != f].mean(axis=0)))
    np.testing.assert_array_equal(model.held_out, expected)


def test_presolve_on_the_command_line_names_what_it_chose(csp: Any) -> None:
    out = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "sbs", "--presolve",
                                         "--json"]).stdout)
    plain = evaluate(csp, SingleBest())
    for s in out["selectors"]:
        assert s["presolve_budget"] == 0.1 and sum(s["presolvers"].values()) == 10  # one per outer fold
        assert s["presolve_pick"] == "best"  # the default rule
        assert 0 <= s["solved_by_presolver"] <= 100 and "after up to 2 pre-solvers" in s["selector"]
        assert s["presolve_entries"] == presolve.DEFAULT_ENTRIES == 2  # the CLI's default is the library's: up to two
    sbs = out["selectors"][0]
    assert sbs["score"] < plain.selector  # on CSP a pre-solver ahead of the single best pays
    without = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--json"]).stdout)["selectors"][0]
    assert without["presolvers"] is None and without["presolve_budget"] is None and without["presolve_pick"] is None
    one_se = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "sbs", "--presolve",
                                            "--presolve-pick", "1se", "--json"]).stdout)["selectors"][0]
    assert one_se["presolve_pick"] == "1se" and one_se["selector"].endswith("pick=1se)")


def test_bad_presolve_settings_are_one_line_errors(tmp_path: Path) -> None:
    from tests.test_aslib import QUALITY, RUNS_HEADER, write

    for budget in ("0", "1", "-0.1"):
        result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--presolve", "--presolve-budget", budget])
        assert result.exit_code == 2 and result.stderr.strip().count("\n") == 0, result.output
        assert "--presolve-budget" in result.stderr
    runs = "".join(f"i{i},1,P,{i % 3}.0,ok\ni{i},1,Q,1.5,ok\n" for i in range(10))
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE x NUMERIC\n@DATA\n"
    directory = write(tmp_path / "q", QUALITY, RUNS_HEADER.replace("runtime NUMERIC", "quality NUMERIC") + runs,
                      features + "".join(f"i{i},1,{i}\n" for i in range(10)),
                      "@RELATION CV\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE fold NUMERIC\n@DATA\n"
                      + "".join(f"i{i},1,{i % 5 + 1}\n" for i in range(10)))
    result = runner.invoke(app, ["aslib", "evaluate", str(directory), "--presolve"])
    assert result.exit_code == 2 and result.stderr.strip().count("\n") == 0, result.output
    assert "--presolve: needs a runtime measure" in result.stderr


def test_ensemble_and_stack_carry_their_combinations_inner_held_out_arms(csp: Any) -> None:
    """ensemble's held-out arms are its chosen vote over the members' inner held-out choices;
    stack's the choices of its combined inner predictions: one arm per training row."""
    from delibctl.registry import LEARNERS
    from delibctl.selection.ensemble import Ensemble, select, vote
    from delibctl.selection.learner import arm_means

    st = setup(csp)
    pool = (SingleBest(), LEARNERS.load("linear")(), Const(3))
    ens = Ensemble(inner=3, choices=pool)
    model = ens.fit(st.features, st.charged, 2)
    inner = ens.scored(st.features, st.charged, 2)
    top, _ = select(inner, ens.size)
    np.testing.assert_array_equal(model.held_out, vote(inner.chosen[:, top], np.ones(len(top)), len(csp.algorithms),
                                                       arm_means(st.charged)))
    stack = LEARNERS.load("stack")(inner=3, choices=(LEARNERS.load("regression")(trees=3), LEARNERS.load("linear")()))
    arms = stack.fit(st.features, st.charged, 2).held_out
    assert arms is not None and arms.shape == (len(st.loss),) and set(arms) <= set(range(len(csp.algorithms)))


class Const(Learner):
    """Always the arm it is given: held-out choices the test can predict."""

    name = "const"

    def __init__(self, arm: int = 0) -> None:
        super().__init__(arm=arm)
        self.arm = arm

    def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
        return ConstantModel(self.arm)


def test_auto_and_ensemble_with_joint_choose_the_candidate_and_the_pre_solver_together() -> None:
    """Arm 0 takes 10 s but times out on a tenth of the rows, arm 1 takes 20 s everywhere, arm 2
    solves exactly that tenth in 1 s. Alone, always-1 is better (20 s against 109); with arm 2
    ahead for 1 s, always-0 is (about 11 s against 21): chosen together (``joint``), auto takes
    always-0 and the pre-solver; by default it keeps always-1 and puts the pre-solver ahead of it."""
    from delibctl.selection.ensemble import Ensemble

    n, cutoff = 100, 100.0
    hard = np.arange(n) % 10 == 0
    loss = np.column_stack([np.where(hard, 10 * cutoff, 10.0), np.full(n, 20.0), np.where(hard, 1.0, 10 * cutoff)])
    after = np.where(loss + 1.0 <= cutoff, loss + 1.0, 10 * cutoff)
    schedules = presolve.Schedules(loss, (after,), (1.0,))
    features = np.arange(n, dtype=float)[:, None]
    auto = Auto(inner=2, choices=(Const(0), Const(1)), joint=True)
    assert auto.fit(features, loss, 1).choice.chosen == "const(arm=1)"  # alone
    # by default the candidate is chosen alone, then the pre-solver for it
    model, pre = Auto(inner=2, choices=(Const(0), Const(1))).fit_scheduled(features, loss, 1, None, schedules)
    assert model.choice.chosen == "const(arm=1)" and pre == Presolver(2, 1.0)  # type: ignore[attr-defined]
    model, pre = auto.fit_scheduled(features, loss, 1, None, schedules)
    assert model.choice.chosen == "const(arm=0)" and pre == Presolver(2, 1.0)  # type: ignore[attr-defined]
    assert dict(model.choice.scores)["const(arm=0)"] == pytest.approx(0.1 * 1.0 + 0.9 * 11.0)  # type: ignore[attr-defined]
    ens, pre = Ensemble(inner=2, choices=(Const(0), Const(1)), size=1, joint=True).fit_scheduled(
        features, loss, 1, None, schedules)
    assert ens.choose(features[:3]).tolist() == [0, 0, 0] and pre == Presolver(2, 1.0)
    # a learner without its own search: fitted as fit fits it, the pre-solver searched for it
    model, pre = Const(1).fit_scheduled(features, loss, 1, None, schedules)
    assert pre == Presolver(2, 1.0)  # for always-1: 1 s on the hard tenth, 21 s elsewhere; 19 s against 20


def test_pick_1se_keeps_a_pre_solver_only_where_its_gain_is_clear() -> None:
    """The selector always takes arm 1 (10 s). Arm 0 ahead for 0.1 s solves row 0 in 0.05 s and
    costs 0.1 s more on the other 39: its mean (9.86 s) is lower than none's (10 s), so ``best``
    takes it, but the gain (0.14 s) is within one standard error of the rows' paired differences
    (0.24 s), so ``1se`` takes none. Where arm 0 solves every other row, both keep it."""
    n = 40
    chosen = np.ones(n, dtype=np.int64)
    for solved, keep in ((np.arange(n) == 0, False), (np.arange(n) % 2 == 0, True)):
        loss = np.column_stack([np.where(solved, 0.05, 1000.0), np.full(n, 10.0)])
        plain = loss.copy()
        after = plain + 0.1
        best, _ = presolve.choose(loss, (after,), plain, (0.1,), chosen)
        assert best == Presolver(0, 0.1)
        one_se, mean = presolve.choose(loss, (after,), plain, (0.1,), chosen, "1se")
        assert one_se == (Presolver(0, 0.1) if keep else NONE)
        assert mean == pytest.approx(5.075 if keep else 10.0)
    with pytest.raises(ValueError, match="--presolve-pick"):
        presolve.choose(loss, (after,), plain, (0.1,), chosen, "median")
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--presolve", "--presolve-pick", "median"])
    assert result.exit_code == 2 and result.stderr.strip().count("\n") == 0 and "--presolve-pick" in result.stderr


def test_presolve_with_repetitions_jobs_and_no_feature_costs(csp: Any) -> None:
    """Two processes give what one gives; without feature costs, a pre-solver saves none, so the
    schedule costs its budget where it fails and the selector's time is uncharged."""
    from delibctl.registry import LEARNERS

    learner = LEARNERS.load("regression")(trees=5)
    one = evaluate(csp, learner, presolve=0.1, repetitions=2, seed=3)
    two = evaluate(csp, learner, presolve=0.1, repetitions=2, seed=3, jobs=2)
    assert one.selector_runs == two.selector_runs and one.presolvers == two.presolvers
    assert sum(one.presolvers.values()) == 20  # 10 folds x 2 repetitions
    free = setup(csp, charge_costs=False, presolve=0.1)
    np.testing.assert_array_equal(free.charged, free.loss)
    b = 2
    expected = np.where(free.loss + free.budgets[b] <= 1200.0, free.loss + free.budgets[b], 12000.0)
    np.testing.assert_allclose(free.after[b], expected)


def test_repeated_inner_splits_all_feed_the_pre_solver_search() -> None:
    """With ``repeats=2`` a model's held-out arms are both splits' (2n rows), and the pre-solver
    is chosen on both: a model whose held-out arms are arm 1 on the first split and arm 0 on the
    second gets the pre-solver the two splits together call for, not the first split's alone.
    Arm 0 takes 10 s but times out on a tenth of the rows, which arm 2 solves in 1 s; arm 1 takes
    2 s everywhere. Ahead of always-1 the pre-solver saves 1 s on a tenth and costs 1 s on the rest
    (2.8 s against 2: none); ahead of always-0 it saves 999 s on the tenth (10 s against 109)."""
    n, cutoff = 100, 100.0
    hard = np.arange(n) % 10 == 0
    loss = np.column_stack([np.where(hard, 10 * cutoff, 10.0), np.full(n, 2.0), np.where(hard, 1.0, 10 * cutoff)])
    after = np.where(loss + 1.0 <= cutoff, loss + 1.0, 10 * cutoff)
    schedules = presolve.Schedules(loss, (after,), (1.0,))

    class Held(Learner):
        """Always arm 1, its held-out arms ``arms[r]`` on split r (``extra`` rows too many)."""

        name = "held"
        uses_features = False

        def __init__(self, arms: tuple[int, ...] = (1,), extra: int = 0) -> None:
            super().__init__(arms=arms, extra=extra)
            self.arms, self.extra = arms, extra

        def fit(self, features: np.ndarray, loss: np.ndarray, seed: int, cost: np.ndarray | None = None) -> Model:
            model = ConstantModel(1)
            held = np.repeat(np.array(self.arms, dtype=np.int64), len(loss))
            object.__setattr__(model, "held_out", np.concatenate([held, held[:self.extra]]))
            return model

    features = np.zeros((n, 1))
    assert Held((1,)).fit_scheduled(features, loss, 1, None, schedules)[1] == NONE  # one split, always-1
    assert Held((0,)).fit_scheduled(features, loss, 1, None, schedules)[1] == Presolver(2, 1.0)
    # both splits together (always-1, then always-0): 6.4 s with it against 55.5 s without
    assert Held((1, 0)).fit_scheduled(features, loss, 1, None, schedules)[1] == Presolver(2, 1.0)
    with pytest.raises(ValueError, match="101 held-out arms for 100 rows"):
        Held((1,), extra=1).fit_scheduled(features, loss, 1, None, schedules)
    # auto and ensemble with repeats=2 carry both splits' arms
    from delibctl.selection.ensemble import Ensemble

    rows = np.arange(n, dtype=float)[:, None]
    for learner in (Auto(inner=2, choices=(Const(0), Const(1)), repeats=2),
                    Ensemble(inner=2, choices=(Const(0), Const(1)), repeats=2)):
        held = learner.fit(rows, loss, 1).held_out
        assert held is not None and held.shape == (2 * n,)


def test_a_two_entry_schedule_is_scored_as_the_oasc_validator_scores_it(csp: Any) -> None:
    """Two pre-solvers one after the other (``--presolvers 2``), each pair of budgets within the
    largest: the matrices agree with the reference scorer on every CSP instance, with and without
    features; a pair's totals are among the times the setup charges after."""
    st = setup(csp, presolve=0.1, presolve_entries=2)
    spent = presolve.offsets(st.budgets, 2)
    assert len(st.after) == len(st.after_plain) == len(spent) and spent[:len(st.budgets)] == st.budgets
    assert all(a + b <= st.budgets[-1] * (1 + 1e-9) for a, b in presolve.pairs(st.budgets))
    assert (st.budgets[5], st.budgets[5]) in presolve.pairs(st.budgets)  # 60 + 60 s, the largest
    assert (st.budgets[5], st.budgets[6]) not in presolve.pairs(st.budgets)
    runs = raw_runs(csp)
    chosen = np.random.default_rng(8).integers(0, len(csp.algorithms), size=len(csp.instances))
    n = len(csp.instances)
    for (a1, a2), (i1, i2) in (((0, 5), (0, 5)), ((5, 11), (4, 4)), ((11, 0), (2, 1))):  # 1.2 + 60 s, 30 + 30, 6 + 3
        b1, b2 = st.budgets[i1], st.budgets[i2]
        pre = Presolver(a1, b1, ((a2, b2),))
        assert pre.spent == b1 + b2 and pre.entries == ((a1, b1), (a2, b2))
        k = spent.index(pre.spent)
        ours = presolve.schedule_loss(st.loss, st.after[k], st.charged, chosen, pre)
        theirs = [oasc_time(csp, runs, i, [(a1, b1), (a2, b2), "features", int(chosen[i])]) for i in range(n)]
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, err_msg=pre.name(csp.algorithms))
        plain = presolve.schedule_loss(st.loss, st.after_plain[k], st.loss, chosen, pre)
        theirs = [oasc_time(csp, runs, i, [(a1, b1), (a2, b2), int(chosen[i])]) for i in range(n)]
        np.testing.assert_allclose(plain, theirs, rtol=1e-12)
        solved = presolve.solved_by(st.loss, pre)
        assert solved.tolist() == [bool(st.loss[i, a1] <= b1 or st.loss[i, a2] <= b2) for i in range(n)]


def test_two_pre_solvers_are_chosen_only_where_the_second_pays() -> None:
    """Arm 0 solves the first fifth of the rows in 1 s, arm 1 the next fifth in 1 s; the selector
    takes arm 2 (50 s) everywhere. One pre-solver repairs a fifth; two (each for 1 s, within the
    largest budget, 2 s) repair two fifths, so ``entries=2`` takes both, the smaller total first;
    with the second fifth solved by nothing, a second pre-solver only costs time: one is kept."""
    n = 50
    part = np.arange(n) // 10
    for second_pays in (True, False):
        loss = np.column_stack([np.where(part == 0, 1.0, 1000.0), np.where((part == 1) & second_pays, 1.0, 1000.0),
                                np.full(n, 50.0)])
        plain = loss.copy()
        budget_s = (1.0, 2.0)
        afters = tuple(plain + t for t in presolve.offsets(budget_s, 2))
        chosen = np.full(n, 2)
        one, _ = presolve.choose(loss, afters[:2], plain, budget_s, chosen)
        assert one == Presolver(0, 1.0)
        two, mean = presolve.choose(loss, afters, plain, budget_s, chosen, entries=2)
        if second_pays:
            assert two == Presolver(0, 1.0, ((1, 1.0),)) and two.name(("A", "B", "C")) == "A@1s + B@1s"
            assert mean == pytest.approx((10 * 1.0 + 10 * 2.0 + 30 * 52.0) / n)
        else:
            assert two == Presolver(0, 1.0)
    with pytest.raises(ValueError, match="--presolvers: a schedule holds 1 or 2"):
        presolve.offsets(budget_s, 3)


def test_presolvers_on_the_command_line(csp: Any) -> None:
    out = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "sbs", "--presolve",
                                         "--presolvers", "2", "--json"]).stdout)["selectors"][0]
    assert out["presolve_entries"] == 2 and "up to 2 pre-solvers" in out["selector"]
    assert sum(out["presolvers"].values()) == 10 and any(" + " in name for name in out["presolvers"])
    one = json.loads(runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "sbs", "--presolve",
                                         "--presolvers", "1", "--json"]).stdout)["selectors"][0]
    assert one["presolve_entries"] == 1 and "after a pre-solver" in one["selector"]
    assert not any(" + " in name for name in one["presolvers"])
    for bad in ("0", "3"):
        result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--presolve", "--presolvers", bad])
        assert result.exit_code == 2 and result.stderr.strip().count("\n") == 0, result.output
        assert "--presolvers: a schedule holds 1 or 2 pre-solvers" in result.stderr
