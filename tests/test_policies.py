"""Online coordination policies (issue 14, item 1): each learns from its own feedback, charges
for reasoning time, says the probability of its choice, and runs on a study's scenes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT
from delibctl.coordination.policies import PolicyError
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.coordination.selectors import Feedback, SelectionRule, SelectorContext
from delibctl.experiments.online import POLICIES
from delibctl.registry import selector_class

runner = CliRunner()
ARMS = (("binary", 10.0), ("qualitative", 40.0), ("quantitative", 100.0))


def build(name: str, profiles: ProfileTable | None = None, **params: float):  # type: ignore[no-untyped-def]
    context = SelectorContext(name, ARMS, SelectionRule("tolerance", 0.1), DEFAULT.learning,
                              profiles or ProfileTable(), params=tuple((k, str(v)) for k, v in params.items()))
    return selector_class(name).build(context)


def play(policy, errors: dict, cycles: int, seed: int = 0) -> list:  # type: ignore[no-untyped-def]
    """A bandit of three arms with noisy errors; the policy's choices, told each outcome."""
    rng, out = np.random.default_rng(seed), []
    for k in range(cycles):
        c = policy.choose(0, rng)
        error = max(0.0, errors[c.arm] + rng.normal(0, 0.02))
        policy.observe(Feedback(k, 0.2 * k, 0, c.process, c.budget_ms, error, c.budget_ms, c.exploration))
        out.append(c)
    return out


@pytest.mark.parametrize("name", POLICIES)
def test_each_policy_learns_the_better_arm_from_its_own_feedback(name: str) -> None:
    # The most expensive arm is far better: worth its time at the default lambda (0.1 m / 90 ms).
    errors = {ARMS[0]: 0.9, ARMS[1]: 0.8, ARMS[2]: 0.1}
    picks = play(build(name), errors, 300)
    late = picks[-100:]
    assert sum(c.arm == ARMS[2] for c in late) >= 80, (name, [c.arm for c in late[-10:]])


@pytest.mark.parametrize("name", POLICIES)
def test_the_utility_charges_for_time_so_equal_errors_go_to_the_cheaper_arm(name: str) -> None:
    errors = {a: 0.3 for a in ARMS}
    late = play(build(name), errors, 300)[-100:]
    counts = [sum(c.arm == a for c in late) for a in ARMS]
    assert counts[2] < 30, (name, counts)  # not the largest budget
    if name == "softmax":  # it stays soft: the two cheaper arms differ by a third of its temperature
        assert counts[2] == min(counts), counts
    else:
        assert counts[0] == max(counts), (name, counts)


@pytest.mark.parametrize("name", POLICIES)
def test_a_choice_carries_the_probability_the_policy_gave_its_arm(name: str) -> None:
    profiles = ProfileTable({(0, d, t): ProcessProfile(q, 5) for (d, t), q in zip(ARMS, (0.5, 0.3, 0.2))})
    policy = build(name, profiles)
    rng = np.random.default_rng(3)
    for _ in range(20):
        probs = policy.probabilities(0)
        assert sum(probs.values()) == pytest.approx(1.0)
        c = policy.choose(0, rng)
        assert 0 < c.propensity <= 1
        if name != "thompson":  # Thompson's is a Monte Carlo estimate of the same thing
            assert c.propensity == pytest.approx(probs[c.arm], abs=1e-12)
        else:
            assert c.propensity == pytest.approx(probs.get(c.arm, 0.0), abs=0.12)


def test_the_profiles_are_the_start_and_the_pooled_fallback_covers_a_class_not_seen() -> None:
    profiles = ProfileTable({(5, "quantitative", 100.0): ProcessProfile(0.05, 20), (5, "binary", 10.0): ProcessProfile(0.9, 20),
                             (5, "qualitative", 40.0): ProcessProfile(0.9, 20)})
    greedy = build("epsilon-greedy", profiles, epsilon=0)
    assert greedy.choose(5, np.random.default_rng(0)).arm == ("quantitative", 100.0)  # its own class
    assert greedy.choose(7, np.random.default_rng(0)).arm == ("quantitative", 100.0)  # pooled: no class 7 data


def test_discounting_and_the_window_forget_what_changed() -> None:
    errors_before = {ARMS[0]: 0.9, ARMS[1]: 0.9, ARMS[2]: 0.1}
    errors_after = {ARMS[0]: 0.9, ARMS[1]: 0.1, ARMS[2]: 0.9}  # the best arm changes
    for name in ("discounted-ucb", "sliding-ucb"):
        policy = build(name)
        play(policy, errors_before, 200)
        late = play(policy, errors_after, 200, seed=1)[-60:]
        assert sum(c.arm == ARMS[1] for c in late) >= 40, name


def test_bad_parameters_are_named() -> None:
    with pytest.raises(PolicyError, match="ucb1 has no parameter 'epsilon'"):
        build("ucb1", epsilon=0.1)
    with pytest.raises(PolicyError, match="c must be a finite number >= 0"):
        selector_class("ucb1").check_params("ucb1", {"c": "-1"})


TINY = """[experiment]
train_trials = 4
block_trials = 2
early_checkpoints = [1]
validation_trials = 2
runs = 3
trials = 3
selectors = ["coordinated", "binary", "quantitative", "random", "qualitative"]
fixed_arms = false
"""  # the policies are compared with the coordinator; the nine fixed arms were half the study's trials


def test_policies_run_on_a_studys_scenes_paired_and_identically_for_any_workers(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(TINY, encoding="utf-8")
    db = tmp_path / "s.db"
    made = runner.invoke(app, ["--db", str(db), "reproduce", "--config", str(config), "--name", "s", "--replicates", "2",
                               "--workers", "1", "--json"])
    assert made.exit_code == 0, made.output
    import sqlite3

    copy = tmp_path / "t.db"
    src, dst = sqlite3.connect(db), sqlite3.connect(copy)
    src.backup(dst)  # the whole store, WAL included
    src.close()
    dst.close()
    got = []
    for store, workers in ((db, "1"), (copy, "2")):
        result = runner.invoke(app, ["--db", str(store), "policies", "--study", "s", "--policy", "ucb1",
                                     "--policy", "thompson", "--param", "ucb1.c=0.05", "--workers", workers, "--json"])
        assert result.exit_code == 0, result.output
        got.append(json.loads(result.stdout))
    assert got[0] == got[1]
    rows = {r["selector"]: r for r in got[0]["policies"]}
    assert set(rows) == {"coordinated", "ucb1", "thompson"} and all(r["runs"] == 6 for r in rows.values())
    # The same trial seeds as the coordinator's, run for run: the comparison is paired.
    con = sqlite3.connect(db)
    seeds = {sel: con.execute("SELECT group_concat(t.seed) FROM trials t JOIN runs r ON r.id = t.run_id "
                              "WHERE r.name LIKE ? ORDER BY r.name, t.trial_index", (f"s-r1:exp2:{sel}%",)).fetchone()
             for sel in ("coordinated", "ucb1")}
    con.close()
    assert seeds["coordinated"] == seeds["ucb1"]
    summary = json.loads(runner.invoke(app, ["--db", str(db), "report", "--study", "s", "--json", "--out",
                                             str(tmp_path / "r")]).stdout)
    assert {"ucb1", "thompson"} <= set(summary["experiment2"])
    again = runner.invoke(app, ["--db", str(db), "policies", "--study", "s", "--policy", "ucb1", "--json"])
    assert again.exit_code == 2 and "was run with --param ucb1.c=0.05" in again.stderr
    for args, said in ((["--policy", "coordinated"], "is not an online policy"),
                       (["--param", "oracle.c=1"], "expected POLICY.KEY=VALUE for one of epsilon-greedy"),
                       (["--policy", "ucb1", "--param", "ucb1.nope=1"], "ucb1 has no parameter 'nope'")):
        bad = runner.invoke(app, ["--db", str(db), "policies", "--study", "s", *args])
        assert bad.exit_code == 2 and said in bad.stderr, (args, bad.output)


def test_the_plain_float_choice_helpers_answer_as_numpy_did() -> None:
    """_one_hot and _argmax (issue 15: plain floats for seven arms) against the numpy forms they
    replaced, on random values with ties, infinities and near-one maxima."""
    from delibctl.coordination.policies import _argmax, _one_hot

    rng = np.random.default_rng(15)
    for _ in range(3000):
        k = int(rng.integers(1, 9))
        values = rng.choice([-np.inf, -1.0, 0.0, 0.5, 0.5 + 1e-13, 2.0], size=k) if rng.random() < 0.4 else rng.normal(size=k)
        tau = rng.choice([10.0, 20.0, 40.0], size=k) if rng.random() < 0.5 else rng.uniform(0, 100, size=k)
        best = np.flatnonzero(values >= values.max() - 1e-12)
        assert _argmax(values, tau) == int(best[np.argmin(tau[best])])
        p = rng.dirichlet(np.ones(k)) if rng.random() < 0.5 else np.eye(k)[0] * (1.0 - rng.choice([0.0, 1e-9, 1e-6, 1e-4]))
        assert _one_hot(p) == bool(np.isclose(p.max(), 1.0))


def test_the_arm_drawn_and_the_posterior_draws_are_numpys_own() -> None:
    """_choice against Generator.choice(p=...) and Thompson's scaled standard normals against
    Generator.normal(loc, scale, size): the same values and the same generator state after."""
    from delibctl.coordination.policies import _choice

    rng = np.random.default_rng(7)
    for _ in range(2000):
        k = int(rng.integers(1, 9))
        p = rng.dirichlet(np.ones(k) * rng.choice([0.1, 1.0, 10.0]))
        seed = int(rng.integers(1 << 32))
        ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        assert _choice(ours, p) == int(theirs.choice(k, p=p))
        assert ours.random() == theirs.random()
        loc, scale = rng.normal(size=k), rng.uniform(0, 2, size=k)
        drawn = loc + scale * ours.standard_normal((5, k))
        assert np.array_equal(drawn, theirs.normal(loc, scale, size=(5, k)))
        assert ours.random() == theirs.random()
