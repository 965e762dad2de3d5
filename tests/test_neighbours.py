"""``knn``, the k-nearest-neighbours learner, and ``also``, which adds a learner auto leaves out
to its candidates: choices checked against a brute-force reading of the rule, the arms the
robot never scored, the settings' checks. knn needs no extra, so these run without scikit-learn."""

from __future__ import annotations

import numpy as np
import pytest
from support import CSP_SCENARIO as CSP
from typer.testing import CliRunner

from delibctl.aslib.scenario import read_scenario
from delibctl.aslib.select import evaluate
from delibctl.cli.app import app
from delibctl.registry import LEARNERS
from delibctl.selection.crossval import Auto, candidates
from delibctl.selection.neighbours import Neighbours

runner = CliRunner()


def brute_force(train_x: np.ndarray, train_loss: np.ndarray, query: np.ndarray, k: int) -> list[int]:
    """The rule read literally, one query at a time: the features signed-log then standardised
    on the training rows; the k nearest by Euclidean distance (ties to the earlier row); the arm
    with the lowest mean loss over the neighbours that scored it; ties to the lower pooled mean,
    then the earlier arm."""
    def z(x: np.ndarray) -> np.ndarray:
        logged = np.sign(x) * np.log1p(np.abs(x))
        base = np.sign(train_x) * np.log1p(np.abs(train_x))
        spread = base.std(axis=0)
        return (logged - base.mean(axis=0)) / np.where(spread > 0, spread, 1.0)

    points, pooled = z(train_x), np.nanmean(train_loss, axis=0)
    out = []
    for q in z(query):
        distance = [float(np.sum((q - p) ** 2)) for p in points]
        near = sorted(range(len(points)), key=lambda i: (distance[i], i))[:k]
        means = []
        for arm in range(train_loss.shape[1]):
            scored = [train_loss[i, arm] for i in near if np.isfinite(train_loss[i, arm])]
            means.append(sum(scored) / len(scored) if scored else np.inf)
        out.append(min(range(len(means)), key=lambda a: (means[a], pooled[a], a)))
    return out


@pytest.mark.parametrize("k", [1, 3, 7])
def test_knn_chooses_what_the_rule_read_literally_chooses(k: int) -> None:
    rng = np.random.default_rng(k)
    x = rng.lognormal(0.0, 2.0, size=(60, 4)) * np.where(rng.random((60, 4)) < 0.2, -1, 1)
    loss = rng.choice([1.0, 3.0, 10.0, 100.0], size=(60, 3))
    loss[rng.random((60, 3)) < 0.3] = np.nan  # arms not scored, as in the robot's samples
    loss[np.isnan(loss).all(axis=1), 0] = 5.0
    query = rng.lognormal(0.0, 2.0, size=(25, 4))
    model = Neighbours(k=k).fit(x[:40], loss[:40], seed=1)
    assert list(model.choose(query)) == brute_force(x[:40], loss[:40], query, k)
    assert list(model.choose(x[40:])) == brute_force(x[:40], loss[:40], x[40:], k)


def test_knn_finds_the_feature_that_decides_the_solver_and_needs_no_extra(tmp_path) -> None:
    from tests.test_aslib import perfect_feature_scenario  # f1 decides, f2 is noise

    result = evaluate(read_scenario(perfect_feature_scenario(tmp_path)), Neighbours(k=3))
    assert result.gap_closed is not None and result.gap_closed >= 0.9
    assert LEARNERS.load("knn").extra is None


def test_knn_on_csp_is_deterministic_and_a_missing_feature_is_the_training_median() -> None:
    sc = read_scenario(CSP)
    a, b = evaluate(sc, Neighbours(k=5), seed=1), evaluate(sc, Neighbours(k=5), seed=7)
    assert a.selector == b.selector  # no randomness: the seed changes nothing
    x = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])
    loss = np.array([[1.0, 9.0], [9.0, 1.0], [9.0, 1.0]])
    model = Neighbours(k=1).fit(x, loss, seed=1)
    assert list(model.choose(np.array([[1.0, np.nan], [np.nan, 20.0]]))) == [1, 1]  # the median row's arm


def test_knn_settings_are_checked() -> None:
    for bad in (0, -3):
        with pytest.raises(ValueError, match="k: must be a whole number of at least 1"):
            Neighbours(k=bad)
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "knn", "--param", "k=2.5"])
    assert result.exit_code == 2 and "--param k: expected a whole number" in result.stderr
    with pytest.raises(ValueError, match="no training instances"):
        Neighbours().fit(np.zeros((0, 2)), np.zeros((0, 2)), seed=1)


def test_also_adds_a_left_out_learner_after_the_candidates_and_says_so() -> None:
    assert not any(c.name == "knn" for c in candidates())  # left out by default
    plain, more = Auto(), Auto(also="knn")
    added = more.pool()[len(plain.pool()):]
    assert [c.describe() for c in more.pool()[:len(plain.pool())]] == [c.describe() for c in plain.pool()]
    assert [c.describe() for c in added] == [f"knn(k={k})" for k in (5, 10, 20, 40)]
    assert "also=knn" in more.describe() and "also" not in plain.describe()
    for text, why in (("svm", "is not a learner auto leaves out"), ("ensemble", "is not a learner auto leaves out"),
                      ("magic", "unknown learner 'magic'"), ("knn,knn", "named twice")):
        with pytest.raises(ValueError, match=why):
            Auto(also=text)
    result = runner.invoke(app, ["aslib", "evaluate", str(CSP), "--selector", "ensemble", "--param", "also=svm"])
    assert result.exit_code == 2 and result.stderr.count("\n") == 1 and "also: 'svm'" in result.stderr


def test_the_learners_listing_says_how_knn_joins_the_candidates() -> None:
    listed = runner.invoke(app, ["aslib", "learners"], env={"COLUMNS": "200"})
    assert listed.exit_code == 0
    (line,) = [row for row in listed.stdout.splitlines() if "also=knn" in row]
    assert "k=5; k=10; k=20; k=40" in line
