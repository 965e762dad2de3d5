"""Issue 29, part 3: the samples keep the percept's raw features (revision 0010), and a
coordinator learns its problem classes from experiment 1's samples of them."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from support import cli, rows, run_ok

from delibctl.config import DEFAULT
from delibctl.coordination.learnt import LearntCoordinator, fit_classes, training_matrix
from delibctl.coordination.rules import SelectionRule
from delibctl.coordination.selectors import SelectorContext
from delibctl.perception import layout_of
from delibctl.store import Store

FEW = ("--trials", "3", "--seed", "5", "--workers", "1")


def _bins(raw: tuple[float, ...]) -> tuple[int, ...]:
    """The default layout's bins from the raw measurements, by the config's own edges."""
    p = DEFAULT.perception
    distance, speed, wall, obj, direction, arrival = raw

    def cut(v: float, edges: tuple[float, ...]) -> int:
        return sum(v >= e for e in edges)

    return (cut(distance, p.distance_edges), cut(speed, p.speed_edges), int(wall), int(obj), int(direction > 0),
            cut(arrival, p.arrival_edges))


def test_stored_features_are_what_the_preprocessor_measured_and_bin_to_the_stored_class(tmp_path: Path) -> None:
    db = tmp_path / "d.db"
    run_ok(db, "train", "--process", "quantitative", *FEW)
    layout = layout_of(DEFAULT.perception, DEFAULT.world)
    assert DEFAULT.perception.features == ("distance", "speed", "wall", "object", "direction", "arrival")
    with Store.open(f"sqlite:///{db}", create=False) as s:
        samples = s.samples_for_runs([r.id for r in s.list_runs()], features=True)
    assert len(samples) > 10
    seen = set()
    for x in samples:
        raw = x["features"]
        assert raw is not None and len(raw) == 6
        assert raw[0] >= 0 and raw[1] >= 0 and raw[2] in (0.0, 1.0) and -1 <= raw[4] <= 1
        assert layout.index(_bins(raw)) == x["problem_class"]
        seen.add(raw)
    # One measurement per cycle (shared by the budgets scored on it), several cycles a trial.
    assert len(seen) == len({(x["trial_index"], x["cycle"]) for x in samples})
    # Features are not digested: the same store without them has the same fingerprint.
    before = run_ok(db, "db", "fingerprint").stdout
    from sqlalchemy import create_engine, text

    engine = create_engine(f"sqlite:///{db}")
    with engine.begin() as conn:
        conn.execute(text("UPDATE samples SET features_json = NULL"))
    engine.dispose()
    assert rows(db, "SELECT count(features_json) FROM samples") == [(0,)]
    assert run_ok(db, "db", "fingerprint").stdout == before


def test_upgrading_a_revision_0009_store_leaves_its_samples_features_not_recorded(tmp_path: Path) -> None:
    from faultlib import at_revision, fill_revision_0001

    from delibctl.store.versions import upgrade

    db = tmp_path / "old.db"
    at_revision(db, "0001")
    counts = fill_revision_0001(db, trials=3, cycles=4)
    at_revision(db, "0009")
    upgrade(f"sqlite:///{db}")
    assert rows(db, "SELECT count(*), count(features_json) FROM samples") == [(counts["samples"], 0)]
    with Store.open(f"sqlite:///{db}", create=False) as s:
        assert s.revision == "0011"
        old = s.samples_for_runs([r.id for r in s.list_runs()], features=True)
    assert len(old) == counts["samples"] and all(f is None for f in old["features"])
    run_ok(db, "db", "check")


def _samples(features: list[tuple[float, ...]], arms: list[tuple[str, float, float]]) -> np.ndarray:
    """Training samples in samples_for_runs' layout: row k scores the arms ``arms[k]`` gives."""
    dtype = [("run_id", "i8"), ("trial_index", "i8"), ("cycle", "i4"), ("problem_class", "i4"), ("process", "U12"),
             ("budget_ms", "f8"), ("error", "f8"), ("acted", "?"), ("modelled_ms", "f8"), ("propensity", "f8"),
             ("features", "O")]
    out = []
    for k, (f, (d, t, e)) in enumerate(zip(features, arms)):
        out.append((1, k // 10, k % 10, 0, d, t, e, True, t, math.nan, f))
    return np.array(out, dtype=dtype)


def test_the_learnt_classes_choose_by_the_features_with_one_arm_scored_per_cycle() -> None:
    rng = np.random.default_rng(3)
    feats, scored = [], []
    for _ in range(400):
        x = (float(rng.uniform(0, 4)), float(rng.uniform(0, 6)), math.inf if rng.random() < 0.3 else 0.5)
        near = x[0] < 2
        # Binary is good near the goalie, quantitative far away; each cycle scores one of them.
        if rng.random() < 0.5:
            scored.append(("binary", 10.0, 0.1 if near else 1.0))
        else:
            scored.append(("quantitative", 100.0, 0.5))
        feats.append(x)
    samples = _samples(feats, scored)
    arms = (("binary", 10.0), ("quantitative", 100.0))
    x, loss = training_matrix(samples, arms)
    assert np.isnan(loss).sum() == len(loss)  # a partial loss matrix: one arm per row
    fitted = fit_classes(samples, arms, SelectionRule("best"), classes=8, min_count=1, params={}, seed=1)
    assert 2 <= fitted.classes <= 8
    coordinator = LearntCoordinator.build(SelectorContext("learnt", arms, fitted=fitted))
    assert coordinator.choose_for((0.5, 3.0, 0.5)).arm == ("binary", 10.0)
    assert coordinator.choose_for((3.5, 3.0, math.inf)).arm == ("quantitative", 100.0)
    # A feature not recorded (NaN) is the training median, not an error.
    assert coordinator.choose_for((math.nan, 3.0, 0.5)).arm in arms
    # The tree walked from its arrays classes every training row as scikit-learn's does.
    from delibctl.coordination.learnt import leaf_size
    from delibctl.selection.partition import Partition

    model = Partition(min_samples_leaf=leaf_size(len(x), {}, 8)).fit(x, loss, 1)
    assert [fitted.classify(tuple(r)) for r in x] == list(model.classify(x))


def test_a_learnt_coordinator_runs_in_an_evaluate_batch_on_the_training_samples(tmp_path: Path) -> None:
    db = tmp_path / "d.db"
    run_ok(db, "train", *FEW)
    run_ok(db, "evaluate", "--selector", "learnt", "--runs", "1", "--param", "classes=12", *FEW)
    learnt = "JOIN runs r ON r.id = t.run_id WHERE r.selector = 'learnt'"
    assert rows(db, f"SELECT count(*) FROM trials t {learnt}") == [(3,)]
    acting = rows(db, f"SELECT count(*), count(features_json) FROM samples s JOIN trials t ON t.id = s.trial_id "
                      f"{learnt} AND s.acted")
    assert acting[0][0] > 0 and acting[0][0] == acting[0][1]
    bad = cli(db, "evaluate", "--selector", "learnt", "--param", "depth=3", *FEW)
    assert bad.exit_code == 2 and "has no parameter 'depth'" in bad.output
    # Without training runs of its set there is nothing to learn from: one line, nothing written.
    none = cli(db, "evaluate", "--selector", "learnt", "--profiles", "empty", "--name", "e2", *FEW)
    assert none.exit_code != 0 and "error:" in none.output, none.output
    assert rows(db, "SELECT count(*) FROM studies WHERE name = 'e2'") == [(0,)]


def test_without_scikit_learn_the_learnt_coordinator_is_one_line_naming_the_extra(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "d.db"
    run_ok(db, "train", "--process", "binary", *FEW)
    monkeypatch.setitem(sys.modules, "sklearn", None)  # import sklearn raises ImportError
    result = cli(db, "evaluate", "--selector", "learnt", "--profiles", "default", "--runs", "1", "--name", "e",
                 *FEW)
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "delibctl[learn]" in lines[0] and lines[0].startswith("error: "), lines
    assert rows(db, "SELECT count(*) FROM studies WHERE name = 'e'") == [(0,)]
