"""Propensities in the store and the score-all-arms mode (issue 14, items 2 and 5)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from support import rows, run_ok
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT
from delibctl.store.check import check_database

runner = CliRunner()


ACTED = ("SELECT t.trial_index, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, s.propensity FROM samples s "
         "JOIN trials t ON t.id = s.trial_id JOIN runs r ON r.id = t.run_id WHERE r.name LIKE '{}%' AND s.acted "
         "ORDER BY t.trial_index, s.cycle")
TRIALS = ("SELECT t.trial_index, t.outcome, t.steps, t.modelled_ms, t.cycles FROM trials t JOIN runs r ON r.id = t.run_id "
          "WHERE r.name LIKE '{}%' ORDER BY r.name, t.trial_index")


def test_scoring_every_arm_changes_nothing_the_goalie_did_and_adds_every_arm(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    run_ok(db, "train", "--trials", "3", "--profiles", "p", "--workers", "1")
    run_ok(db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "3", "--name", "plain",
        "--workers", "1")
    run_ok(db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "3", "--name", "all",
        "--score-all-arms", "--workers", "2")
    assert rows(db, TRIALS.format("all")) == rows(db, TRIALS.format("plain"))
    assert rows(db, ACTED.format("all")) == rows(db, ACTED.format("plain"))
    per_cycle = rows(db, "SELECT count(*), count(DISTINCT s.process || s.budget_ms), sum(s.acted) FROM samples s "
                         "JOIN trials t ON t.id = s.trial_id JOIN runs r ON r.id = t.run_id WHERE r.name LIKE 'all%' "
                         "GROUP BY t.id, s.cycle")
    arms = 1 + 2 * DEFAULT.processes.max_chain  # binary's 1 budget, max_chain each for the others
    assert per_cycle and set(per_cycle) == {(arms, arms, 1)}
    assert check_database(f"sqlite:///{db}").ok


def test_acting_samples_record_the_probability_of_their_arm(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    run_ok(db, "evaluate", "--selector", "random", "--runs", "1", "--trials", "4", "--workers", "1")
    got = rows(db, "SELECT process, propensity, acted FROM samples")
    assert got and all(acted for _, _, acted in got)
    for process, p, _ in got:  # a process first, uniformly; then one of its budgets
        assert p == (1 / 3 if process == "binary" else 1 / (3 * DEFAULT.processes.max_chain))
    run_ok(db, "train", "--process", "qualitative", "--trials", "1", "--profiles", "q", "--workers", "1")
    trained = rows(db, "SELECT acted, propensity FROM samples s JOIN trials t ON t.id = s.trial_id "
                       "JOIN runs r ON r.id = t.run_id WHERE r.kind = 'train'")
    assert {(a, p) for a, p in trained} == {(1, 1.0), (0, None)}  # shallower budgets scored, not chosen
    con = sqlite3.connect(db)
    con.execute("UPDATE samples SET propensity = 1.5 WHERE id = (SELECT min(id) FROM samples)")
    con.commit()
    con.close()
    report = check_database(f"sqlite:///{db}")
    assert any(v.startswith("samples.propensity: 1 outside (0, 1]") for v in report.violations)


def test_score_all_arms_is_refused_with_learn(tmp_path: Path) -> None:
    result = runner.invoke(app, ["--db", str(tmp_path / "s.db"), "evaluate", "--selector", "coordinated", "--learn",
                                 "--score-all-arms"])
    assert result.exit_code == 2 and "--score-all-arms: not with --learn" in result.stderr
    assert not (tmp_path / "s.db").exists()
