"""ASlib out and in (issue 14, items 5 and 6): `aslib export` writes a scenario `aslib evaluate`
and liac-arff read back; `aslib evaluate` on hand-made runtime and quality scenarios."""

from __future__ import annotations

import json
from pathlib import Path

import arff
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from delibctl.aslib.scenario import read_scenario
from delibctl.aslib.select import evaluate, loss_matrix
from delibctl.cli.app import app
from delibctl.config import DEFAULT
from delibctl.selection.classes import BinsLearner, Profiles, select

runner = CliRunner()
FILES = ("description.txt", "algorithm_runs.arff", "feature_values.arff", "feature_runstatus.arff",
         "feature_costs.arff", "cv.arff", "readme.txt")


def cli(*args: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, list(args))


def ok(*args: str):  # type: ignore[no-untyped-def]
    result = cli(*args)
    assert result.exit_code == 0, result.output
    return result


def one_line_error(result, *words: str) -> None:  # type: ignore[no-untyped-def]
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for w in words:
        assert w in lines[0], lines[0]


# ------------------------------------------------------------------ export, read back


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("aslib")
    db = str(base / "s.db")
    ok("--db", db, "train", "--trials", "3", "--profiles", "p", "--workers", "1")
    ok("--db", db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "3", "--trials", "3",
       "--score-all-arms", "--name", "all", "--workers", "1")
    ok("--db", db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "1", "--trials", "2",
       "--name", "plain", "--workers", "1")
    ok("--db", db, "aslib", "export", "all", str(base / "sc"))
    return base / "s.db", base / "sc"


def _arff(path: Path) -> dict:  # type: ignore[type-arg]
    data = arff.loads(path.read_text(encoding="utf-8"))
    assert all(v is not None for row in data["data"] for v in row), f"{path.name} has a missing value"
    return data


def test_export_writes_a_complete_scenario_of_the_batch(exported: tuple[Path, Path]) -> None:
    db, sc = exported
    assert sorted(p.name for p in sc.iterdir()) == sorted(FILES)
    desc = yaml.safe_load((sc / "description.txt").read_text())
    for key in ("scenario_id", "performance_measures", "maximize", "performance_type", "algorithm_cutoff_time",
                "algorithm_cutoff_memory", "features_cutoff_time", "features_cutoff_memory", "features_deterministic",
                "features_stochastic", "algorithms_deterministic", "algorithms_stochastic", "number_of_feature_steps",
                "default_steps", "feature_steps", "metainfo_algorithms"):
        assert key in desc, key
    assert desc["performance_measures"] == ["prediction_error", "modelled_time"]
    assert desc["maximize"] == [False, False] and desc["performance_type"] == ["solution_quality"] * 2

    runs = _arff(sc / "algorithm_runs.arff")
    assert [n for n, _ in runs["attributes"]] == ["instance_id", "repetition", "algorithm", "prediction_error",
                                                  "modelled_time", "runstatus"]
    instances = sorted({r[0] for r in runs["data"]})
    algorithms = sorted({r[2] for r in runs["data"]})
    assert sorted(desc["metainfo_algorithms"]) == algorithms == sorted(desc["algorithms_deterministic"])
    assert len(algorithms) == ARMS and "quantitative@100ms" in algorithms
    pairs = [(r[0], r[2]) for r in runs["data"]]
    assert len(pairs) == len(set(pairs)) == len(instances) * len(algorithms)  # every instance x algorithm, once
    assert {r[5] for r in runs["data"]} == {"ok"}

    # The rows are the store's samples: as many, with the same errors.
    import sqlite3

    con = sqlite3.connect(db)
    n, total = con.execute("SELECT count(*), sum(s.error) FROM samples s JOIN trials t ON t.id = s.trial_id "
                           "JOIN runs r ON r.id = t.run_id WHERE r.name LIKE 'all%'").fetchone()
    con.close()
    assert n == len(runs["data"]) and sum(r[3] for r in runs["data"]) == pytest.approx(total, rel=1e-12)

    features = _arff(sc / "feature_values.arff")
    assert [n for n, _ in features["attributes"]][2:] == list(DEFAULT.perception.features)
    assert sorted(r[0] for r in features["data"]) == instances
    sizes = (3, 3, 2, 4, 2, 3)  # the bins per feature (the paper's five, then arrival's)
    assert all(0 <= v < s for r in features["data"] for v, s in zip(r[2:], sizes))
    for name in ("feature_runstatus.arff", "feature_costs.arff"):
        assert sorted(r[0] for r in _arff(sc / name)["data"]) == instances

    cv = _arff(sc / "cv.arff")
    assert sorted(r[0] for r in cv["data"]) == instances  # every instance, in one fold each
    fold_of_trial: dict[str, set[int]] = {}
    for iid, _, fold in cv["data"]:
        fold_of_trial.setdefault(iid.rsplit("-c", 1)[0], set()).add(int(fold))
    assert len(fold_of_trial) == 9 and all(len(f) == 1 for f in fold_of_trial.values())  # a trial stays in its fold
    assert {f for fs in fold_of_trial.values() for f in fs} == set(range(1, 10))  # 9 trials: 9 folds
    assert "--score-all-arms" in (sc / "readme.txt").read_text()


ARMS = 1 + 2 * DEFAULT.processes.max_chain  # binary's one budget, each chain depth of the other two


def test_evaluate_reads_an_exported_scenario_back(exported: tuple[Path, Path]) -> None:
    _, sc = exported
    out = json.loads(ok("aslib", "evaluate", str(sc), "--json").stdout)
    assert out["instances"] == len(read_scenario(sc).instances) and out["algorithms"] == ARMS
    assert out["measure"] == "prediction_error" and out["maximize"] is False and out["par10"] is False
    (sel,) = out["selectors"]
    assert out["vbs"] <= out["sbs"] and out["vbs"] <= sel["score"] and out["vbs"] <= out["sbs_folds"]
    assert out["feature_costs_charged"] is False  # exported features cost nothing (and quality is not time)
    if out["sbs"] > out["vbs"]:
        assert sel["gap_closed"] == pytest.approx((out["sbs"] - sel["score"]) / (out["sbs"] - out["vbs"]))
    text = ok("aslib", "evaluate", str(sc)).stdout
    for word in ("VBS", "SBS", "selector bins", "gap closed"):
        assert word in text
    cheap = json.loads(ok("aslib", "evaluate", str(sc), "--json", "--measure", "modelled_time").stdout)
    assert cheap["vbs"] == pytest.approx(10.0) and cheap["sbs_algorithm"] == "binary@10ms"


def test_export_refuses_what_is_not_a_full_information_batch(exported: tuple[Path, Path], tmp_path: Path) -> None:
    db, sc = exported
    one_line_error(cli("--db", str(db), "aslib", "export", "plain", str(tmp_path / "x")), "--score-all-arms")
    one_line_error(cli("--db", str(db), "aslib", "export", "nosuch", str(tmp_path / "x")), "nosuch")
    assert not (tmp_path / "x").exists()
    one_line_error(cli("--db", str(db), "aslib", "export", "all", str(sc)), "--replace")
    ok("--db", str(db), "aslib", "export", "all", str(sc), "--replace")
    one_line_error(cli("--db", str(db), "aslib", "export", "all", str(tmp_path / "no" / "dir")), "does not exist")


# ------------------------------------------------------------------ hand-made scenarios


def write(directory: Path, description: str, runs: str, features: str, cv: str) -> Path:
    directory.mkdir()
    for name, text in (("description.txt", description), ("algorithm_runs.arff", runs),
                       ("feature_values.arff", features), ("cv.arff", cv)):
        (directory / name).write_text(text)
    return directory


RUNTIME = """scenario_id: TINY
performance_measures:
  - runtime
maximize:
  - false
performance_type:
  - runtime
algorithm_cutoff_time: 10
algorithm_cutoff_memory: '?'
features_cutoff_time: 10
features_cutoff_memory: '?'
metainfo_algorithms:
  A: {configuration: '', deterministic: true}
  B: {configuration: '', deterministic: true}
"""
RUNS_HEADER = """@RELATION ALGORITHM_RUNS_TINY
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE algorithm STRING
@ATTRIBUTE runtime NUMERIC
@ATTRIBUTE runstatus {ok, timeout, memout, not_applicable, crash, other}
@DATA
"""
CV_HEADER = "@RELATION CV\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE fold NUMERIC\n@DATA\n"


def perfect_feature_scenario(tmp_path: Path) -> Path:
    """40 instances; feature f1 (0/1) decides the best solver (A solves f1 = 0 in 1 s and times out
    on f1 = 1, B the reverse in 2 s); f2 is noise."""
    runs, feats, cv = [], [], []
    for i in range(40):
        f1, f2 = i % 2, (i // 2) % 3
        a, b = ("1.0,ok", "10.0,timeout") if f1 == 0 else ("10.0,timeout", "2.0,ok")
        runs += [f"i{i},1,A,{a}", f"i{i},1,B,{b}"]
        feats.append(f"i{i},1,{f2 * 7.5},{f1}")
        cv.append(f"i{i},1,{(i // 2) % 10 + 1}")  # each fold two of each kind: balanced training folds
    features = ("@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n"
                "@ATTRIBUTE f2 NUMERIC\n@ATTRIBUTE f1 NUMERIC\n@DATA\n")
    return write(tmp_path / "perfect", RUNTIME, RUNS_HEADER + "\n".join(runs) + "\n", features + "\n".join(feats) + "\n",
                 CV_HEADER + "\n".join(cv) + "\n")


def test_a_feature_that_decides_the_solver_closes_the_gap(tmp_path: Path) -> None:
    out = json.loads(ok("aslib", "evaluate", str(perfect_feature_scenario(tmp_path)), "--json").stdout)
    assert out["par10"] is True
    assert out["vbs"] == pytest.approx(1.5)  # half the instances in 1 s, half in 2 s
    assert out["sbs_folds"] == pytest.approx((1.0 + 100.0) / 2) and out["sbs"] == pytest.approx(50.5)
    (sel,) = out["selectors"]
    assert sel["gap_closed"] >= 0.9 and sel["score"] == pytest.approx(1.5)
    sc = read_scenario(tmp_path / "perfect")
    model = BinsLearner().fit(sc.feature_values, loss_matrix(sc, 0), seed=1)
    assert sc.features[model.classes.features[0]] == "f1"  # the informative feature ranks first
    sbs = json.loads(ok("aslib", "evaluate", str(tmp_path / "perfect"), "--json", "--selector", "sbs").stdout)
    assert sbs["selectors"][0]["gap_closed"] == pytest.approx(0.0)


def test_the_layout_of_published_scenarios_is_read(tmp_path: Path) -> None:
    """As aslib_data writes them: spaces in the runstatus header, a quoted '?', empty keys,
    feature steps with provides/requires, capitalised feature names, missing feature values."""
    directory = perfect_feature_scenario(tmp_path)
    desc = RUNTIME.replace("algorithm_cutoff_memory: '?'", 'algorithm_cutoff_memory: "?"') + (
        "algorithms_stochastic: \nfeatures_stochastic: \nnumber_of_feature_steps: 2\nfeature_steps:\n"
        "    Pre:\n      provides:\n        - f1\n    Basic:\n      requires: \n        - Pre\n"
        "      provides:\n        - F2\ndefault_steps: \n    - Pre\n")
    (directory / "description.txt").write_text(desc)
    runs = (directory / "algorithm_runs.arff").read_text()
    (directory / "algorithm_runs.arff").write_text(
        runs.replace("{ok, timeout, memout, not_applicable, crash, other}", "{ok , timeout , memout , not_applicable , crash , other}"))
    lines = (directory / "feature_values.arff").read_text().replace("@ATTRIBUTE f2", "@ATTRIBUTE F2").splitlines()
    lines = [line.replace(f",{line.split(',')[2]},", ",?,", 1) if line.startswith("i") and int(line.split(",")[0][1:]) % 4 == 0
             else line for line in lines]
    (directory / "feature_values.arff").write_text("\n".join(lines) + "\n")
    sc = read_scenario(directory)
    assert sc.features == ("F2", "f1") and np.isnan(sc.feature_values[0, 0]) and not np.isnan(sc.feature_values[1, 0])
    out = json.loads(ok("aslib", "evaluate", str(directory), "--json").stdout)
    assert out["feature_steps"] == ["Pre"] and out["features_used"] == 1  # the default step alone
    assert out["selectors"][0]["gap_closed"] >= 0.9


def test_par10_with_timeouts_and_repetitions_is_exact(tmp_path: Path) -> None:
    runs = RUNS_HEADER + "\n".join([
        "i1,1,A,3.0,ok", "i1,2,A,5.0,ok",  # A on i1: (3 + 5) / 2 = 4
        "i1,1,B,12.0,ok",  # over the cutoff though "ok": 10 x 10 = 100
        "i2,1,A,10.0,timeout",  # 100
        "i2,1,B,2.0,ok", "i2,2,B,?,memout",  # (2 + 100) / 2 = 51
    ]) + "\n"
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE x NUMERIC\n@DATA\ni1,1,0\ni2,1,1\n"
    sc = read_scenario(write(tmp_path / "par10", RUNTIME, runs, features, CV_HEADER + "i1,1,1\ni2,1,2\n"))
    np.testing.assert_allclose(loss_matrix(sc, 0), [[4.0, 100.0], [100.0, 51.0]])
    result = evaluate(sc, BinsLearner())
    assert result.vbs == pytest.approx(27.5)
    assert (result.sbs_name, result.sbs) == ("A", pytest.approx(52.0))
    # Each fold trains on the other instance alone, whose best is the wrong solver here.
    assert result.sbs_folds == pytest.approx(100.0) and result.selector == pytest.approx(100.0)
    # Worse than the overall SBS: a negative gap, not clipped to 0.
    assert result.gap_closed == pytest.approx((52.0 - 100.0) / (52.0 - 27.5)) and result.gap_closed_folds == pytest.approx(0.0)


QUALITY = """scenario_id: QMAX
performance_measures: [quality]
maximize: [true]
performance_type: [solution_quality]
algorithm_cutoff_time: ?
algorithm_cutoff_memory: ?
features_cutoff_time: ?
features_cutoff_memory: ?
"""


def test_a_maximised_quality_scenario_is_scored_the_right_way_up(tmp_path: Path) -> None:
    """P is good (quality 9) on small x and poor (1) on large x; Q steady at 5 on both."""
    runs, feats, cv = [], [], []
    for i in range(30):
        x = float(i)
        p = 9.0 if i < 15 else 1.0
        runs += [f"i{i},1,P,{p},ok", f"i{i},1,Q,5.0,ok"]
        feats.append(f"i{i},1,{x}")
        cv.append(f"i{i},1,{i % 10 + 1}")
    header = RUNS_HEADER.replace("runtime NUMERIC", "quality NUMERIC")
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n@ATTRIBUTE x NUMERIC\n@DATA\n"
    directory = write(tmp_path / "qmax", QUALITY, header + "\n".join(runs) + "\n", features + "\n".join(feats) + "\n",
                      CV_HEADER + "\n".join(cv) + "\n")
    out = json.loads(ok("aslib", "evaluate", str(directory), "--json", "--bins", "2").stdout)
    assert out["maximize"] is True and out["par10"] is False
    assert out["vbs"] == pytest.approx(7.0)  # 9 on the first half, 5 on the second
    assert out["sbs"] == pytest.approx(5.0) and out["sbs_algorithm"] == "P"  # tie: the first
    (sel,) = out["selectors"]
    assert sel["score"] <= out["vbs"] + 1e-12
    assert sel["gap_closed"] >= 0.9
    assert "higher is better" in ok("aslib", "evaluate", str(directory)).stdout.replace("\n", " ")


def test_tolerance_takes_the_cheapest_algorithm_close_enough_to_the_best() -> None:
    profiles = Profiles(np.array([[0.30, 0.25, 0.20]]), np.array([0.30, 0.25, 0.20]))
    cost = np.array([[10.0, 40.0, 100.0]])
    cls = np.zeros(1, dtype=np.int64)
    assert select(profiles, cls, "best")[0] == 2
    assert select(profiles, cls, "tolerance", cost=cost, tolerance=0.06)[0] == 1
    assert select(profiles, cls, "tolerance", cost=cost, tolerance=0.1)[0] == 0
    assert select(profiles, cls, "tolerance", cost=cost, tolerance=0.0)[0] == 2


def test_a_training_fold_too_small_to_cross_validate_is_one_line_naming_it(tmp_path: Path) -> None:
    """Three instances in two folds: the second trains on one instance, which an inner
    cross-validation (``auto``, ``ensemble``, ``stack``, ``--presolve``) cannot split. Each says
    so in one line naming itself, not the fitting library's words about an empty array; a
    learner that does not cross-validate inside its fold still scores the scenario."""
    pytest.importorskip("sklearn", reason="the learn extra (pip install 'delibctl[learn]') is not installed")
    rows = ("i0,1,A,1.0,ok", "i0,1,B,3.0,ok", "i1,1,A,4.0,ok", "i1,1,B,2.0,ok", "i2,1,A,10.0,timeout",
            "i2,1,B,5.0,ok")
    runs = RUNS_HEADER + "".join(f"{row}\n" for row in rows)
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n"
    features += "@ATTRIBUTE x NUMERIC\n"
    features += "@DATA\n"
    directory = str(write(tmp_path / "three", RUNTIME, runs, features + "i0,1,0\ni1,1,1\ni2,1,2\n",
                          CV_HEADER + "i0,1,1\ni1,1,2\ni2,1,2\n"))
    for selector in ("auto", "ensemble", "stack"):
        one_line_error(cli("aslib", "evaluate", directory, "--selector", selector),
                       f"{selector}: cannot cross-validate inside a training set of 1 instance")
    one_line_error(cli("aslib", "evaluate", directory, "--selector", "regression", "--presolve"),
                   "regression: cannot cross-validate inside a training set of 1 instance")
    out = json.loads(ok("aslib", "evaluate", directory, "--selector", "regression", "--json").stdout)
    assert out["instances"] == 3 and out["selectors"][0]["score"] is not None


def test_a_scenario_of_one_algorithm_is_scored_without_warnings(tmp_path: Path) -> None:
    """Nothing to select: each selector takes the one algorithm and scores the VBS (= the SBS);
    the gap is undefined (null), not a division by zero; and no fitting library's warning is
    printed (a forest fitted on a one-column target warned, once per fit)."""
    pytest.importorskip("sklearn", reason="the learn extra (pip install 'delibctl[learn]') is not installed")
    import warnings

    runs = RUNS_HEADER + "".join(f"i{i},1,A,{1.0 + i},ok\n" for i in range(6))
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n"
    features += "@ATTRIBUTE x NUMERIC\n"
    features += "@DATA\n" + "".join(f"i{i},1,{i % 3}\n" for i in range(6))
    directory = str(write(tmp_path / "one", RUNTIME, runs, features, CV_HEADER + "".join(f"i{i},1,{i % 3 + 1}\n"
                                                                                         for i in range(6))))
    # ensemble cross-validates every learner in auto's pool (bins, sbs, regression, linear,
    # classification, svm, partition) on the way; pairregr and knn are outside that pool.
    selectors = ("regression", "pairregr", "knn", "ensemble")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        out = json.loads(ok("aslib", "evaluate", directory, "--json", *(w for s in selectors for w in ("--selector", s)))
                         .stdout)
    assert [f"{w.category.__name__}: {w.message}" for w in seen] == []
    assert out["vbs"] == pytest.approx(3.5) and out["sbs"] == pytest.approx(3.5)
    assert len(out["selectors"]) == len(selectors)
    for sel in out["selectors"]:
        assert sel["score"] == pytest.approx(3.5) and sel["gap_closed"] is None, sel


def test_bad_scenarios_are_one_line_errors(tmp_path: Path) -> None:
    good = perfect_feature_scenario(tmp_path)
    one_line_error(cli("aslib", "evaluate", str(tmp_path / "nothing")), "no such directory")
    (tmp_path / "file").write_text("x")
    one_line_error(cli("aslib", "evaluate", str(tmp_path / "file")), "not a directory")

    def variant(name: str, **files: str | None) -> str:
        directory = tmp_path / name
        directory.mkdir()
        for f in good.iterdir():
            text = files.get(f.name, f.read_text())
            if text is not None:
                (directory / f.name).write_text(text)
        return str(directory)

    one_line_error(cli("aslib", "evaluate", variant("nocv", **{"cv.arff": None})), "cv.arff", "missing")
    one_line_error(cli("aslib", "evaluate", variant("garbled", **{"algorithm_runs.arff": "@RELATION x\n@DATA\n1,2\n@FOO"})),
                   "algorithm_runs.arff", "malformed ARFF")
    renamed = (good / "description.txt").read_text().replace("  - runtime\nmaximize", "  - PAR1\nmaximize")
    one_line_error(cli("aslib", "evaluate", variant("measure", **{"description.txt": renamed})), "PAR1")
    kind = (good / "description.txt").read_text().replace("performance_type:\n  - runtime", "performance_type:\n  - speed")
    one_line_error(cli("aslib", "evaluate", variant("kind", **{"description.txt": kind})), "performance_type")
    no_cutoff = (good / "description.txt").read_text().replace("algorithm_cutoff_time: 10", "algorithm_cutoff_time: '?'")
    one_line_error(cli("aslib", "evaluate", variant("cutoff", **{"description.txt": no_cutoff})), "cutoff")
    one_line_error(cli("aslib", "evaluate", variant("yaml", **{"description.txt": "a: [b\n"})), "YAML")
    short_cv = "\n".join((good / "cv.arff").read_text().splitlines()[:-1]) + "\n"
    one_line_error(cli("aslib", "evaluate", variant("cvgap", **{"cv.arff": short_cv})), "in no fold")
    one_line_error(cli("aslib", "evaluate", str(good), "--measure", "memory"), "unknown performance measure")
    one_line_error(cli("aslib", "evaluate", str(good), "--bins", "1"), "--bins")
    one_line_error(cli("aslib", "evaluate", str(good), "--selector", "magic"), "--selector")
    one_line_error(cli("aslib", "evaluate", str(good), "--rule", "tolerance"), "second performance measure")
    one_line_error(cli("aslib", "evaluate", str(good), "--rule", "cheapest"), "--rule")
    one_line_error(cli("aslib", "evaluate", str(good), "--repetitions", "0"), "--repetitions")
    one_line_error(cli("aslib", "evaluate", str(good), "--jobs", "0"), "--jobs")
    one_line_error(cli("aslib", "evaluate", str(good), "--seed", "-1"), "--seed: must be >= 0")  # numpy's words named no option
    one_line_error(cli("aslib", "evaluate", str(good), "--selector", "sbs", "--param", "trees=3"),
                   "--param: sbs: unknown setting 'trees' (sbs has no settings)")  # not "(choose from )"
    # An option no selector named reads is refused, not dropped from a run that then looks made with it.
    for extra, why in ((["--presolve-budget", "0.2"], "--presolve-budget: only with --presolve"),
                       (["--presolvers", "1"], "--presolvers: only with --presolve"),
                       (["--presolve-pick", "1se"], "--presolve-pick: only with --presolve"),
                       (["--selector", "sbs", "--bins", "4"], "--bins: only for --selector bins"),
                       (["--selector", "sbs", "--rule", "tolerance"], "--rule: only for --selector bins or partition"),
                       (["--tolerance", "0.5"], "--tolerance: only with --rule tolerance")):
        one_line_error(cli("aslib", "evaluate", str(good), *extra), why)
