"""Off-policy evaluation (issue 14, item 3): the estimators on logs whose answer is known, and
`delibctl ope` on a stored log beside the selector's own run on the same scenes."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from support import cli
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.experiments import ope

runner = CliRunner()
ARMS = (("binary", 10.0), ("quantitative", 100.0))


def synthetic(n_trials: int, seed: int, *, p_quant: float = 0.5, full: bool = False) -> ope.Log:
    """Two classes, two arms; the logger picks quantitative with ``p_quant``. Errors: binary
    0.6 (class 0) / 0.2 (class 1), quantitative 0.1, plus noise."""
    rng = np.random.default_rng(seed)
    cycles = 10
    n = n_trials * cycles
    cls = rng.integers(0, 2, size=n)
    arm = (rng.random(n) < p_quant).astype(int)
    mean = np.where(cls == 0, 0.6, 0.2)[:, None] * np.array([1, 0]) + np.array([0, 0.1])
    errors = np.clip(mean + rng.normal(0, 0.05, size=(n, 2)), 0, None)
    ms = np.tile([10.0, 100.0], (n, 1))
    return ope.Log(np.repeat(np.arange(n_trials), cycles), cls, arm, np.where(arm == 1, p_quant, 1 - p_quant),
                   errors[np.arange(n), arm], ms[np.arange(n), arm], ARMS,
                   errors if full else None, ms if full else None)


def always(arm: tuple[str, float]):  # type: ignore[no-untyped-def]
    return lambda c: {arm: 1.0}


def test_the_estimators_recover_a_known_value_and_dr_is_exact_with_a_perfect_model() -> None:
    log = synthetic(400, 1, p_quant=0.3, full=True)
    pi = ope.target_matrix(log, always(ARMS[1]))
    truth = float(log.all_error[:, 1].mean())  # what always-quantitative would have erred
    perfect = ProfileTable({(c, *ARMS[1], ): ProcessProfile(float(log.all_error[log.problem_class == c, 1].mean()), 50)
                            for c in (0, 1)} | {(c, *ARMS[0]): ProcessProfile(float(log.all_error[log.problem_class == c, 0].mean()), 50)
                                               for c in (0, 1)})
    got = ope.evaluate(log, pi, perfect, lam=0.0, resamples=300)
    e = got["error_m"]
    assert e["full information"]["mean"] == pytest.approx(truth)
    for name in ("IPW", "SNIPW", "DR"):
        assert e[name]["low"] <= truth <= e[name]["high"], (name, e[name], truth)
    assert abs(e["DR"]["mean"] - truth) < abs(e["IPW"]["mean"] - truth) + 1e-9  # the model takes out the noise
    assert got["modelled_ms"]["DR"]["mean"] == pytest.approx(100.0)
    assert got["effective_sample_size"] == pytest.approx(np.sum(log.arm == 1), rel=1e-9)


def test_ipw_is_unbiased_over_many_logs_and_the_interval_covers_about_95_percent() -> None:
    truth_fixed = 0.1  # always quantitative: its mean error, by construction
    covered, means = 0, []
    for seed in range(60):
        log = synthetic(60, 100 + seed, p_quant=0.4)
        got = ope.evaluate(log, ope.target_matrix(log, always(ARMS[1])), ProfileTable(), lam=0.0, resamples=200)
        iv = got["error_m"]["IPW"]
        means.append(iv["mean"])
        covered += iv["low"] <= truth_fixed <= iv["high"]
    assert np.mean(means) == pytest.approx(truth_fixed, abs=0.005)
    assert covered >= 52  # of 60: a 95% interval (percentile bootstrap, so roughly)


def test_a_target_choosing_an_arm_the_log_never_ran_is_refused() -> None:
    log = synthetic(5, 0)
    with pytest.raises(ValueError, match="qualitative at 40 ms, which the log never ran"):
        ope.target_matrix(log, always(("qualitative", 40.0)))


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("ope") / "s.db"
    for args in (["train", "--trials", "3", "--profiles", "p"],
                 ["evaluate", "--selector", "random", "--runs", "2", "--trials", "4", "--score-all-arms", "--name", "log"]):
        result = cli(db, *args, "--workers", "1")
        assert result.exit_code == 0, result.output
    return db


def test_ope_puts_the_estimates_beside_the_selectors_own_run_on_the_same_scenes(logged: Path, tmp_path: Path) -> None:
    result = cli(logged, "ope", "--log", "log", "--selector", "ucb1", "--profiles", "p", "--json", "--out", str(tmp_path / "r"))
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    assert set(got["error_m"]) == {"IPW", "SNIPW", "DR", "full information"}  # every arm was scored
    assert got["on_policy"]["batch"] == "log~ucb1" and got["logged_by"] == "random"
    assert 0 < got["matched_share"] < 1  # a deterministic target: only where random happened to choose its arm
    con = sqlite3.connect(logged)
    seeds = [con.execute("SELECT group_concat(t.seed) FROM trials t JOIN runs r ON r.id = t.run_id WHERE r.name LIKE ? "
                         "ORDER BY r.name, t.trial_index", (f"{name}/%",)).fetchone() for name in ("log", "log~ucb1")]
    con.close()
    assert seeds[0] == seeds[1]  # the same scenes
    assert sorted(p.name for p in (tmp_path / "r").glob("*.png")) == ["ope_error_m.png", "ope_utility.png"]
    again = cli(logged, "ope", "--log", "log", "--selector", "ucb1", "--profiles", "p", "--json")
    assert again.exit_code == 0 and json.loads(again.stdout) == {**got}  # the stored run is reused, not rerun
    shown = runner.invoke(app, ["--db", str(logged), "ope", "--log", "log", "--selector", "ucb1", "--profiles", "p"],
                          env={"COLUMNS": "300"})  # wide enough that no cell wraps
    assert shown.exit_code == 0, shown.output
    report = (tmp_path / "r" / "report.md").read_text(encoding="utf-8")
    for row in ("SNIPW", "full information", "on-policy run (log~ucb1)"):  # the same rows, printed and reported
        assert row in shown.stdout and row in report


def test_the_ope_report_and_the_cli_do_not_import_each_other() -> None:
    """The table's rows live in the report; the command imports them, never the other way."""
    import ast

    import delibctl.report.ope as report

    tree = ast.parse(Path(report.__file__).read_text(encoding="utf-8"))
    imported = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not [m for m in imported if m.startswith("delibctl.cli")]


def test_ope_refuses_what_it_cannot_estimate(logged: Path) -> None:
    for args, said in ((["--log", "train-all-p-s1", "--selector", "coordinated"], "is a train batch"),
                       (["--log", "log", "--selector", "oracle", "--no-on-policy"], "does not say its choice probabilities"),
                       (["--log", "nope", "--selector", "coordinated"], "nope"),
                       (["--log", "log", "--selector", "binary", "--param", "c=1"], "--param: only for a selector")):
        result = cli(logged, "ope", *args)
        assert result.exit_code == 2 and said in result.stderr, (args, result.output)
        assert len(result.stderr.strip().splitlines()) == 1
