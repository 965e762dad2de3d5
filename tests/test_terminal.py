"""What a newcomer reads on the terminal (issue 28, item 7): a near miss gets "did you mean", a
list that matched nothing says so, a file written is named, a default profile set is said, and
an option's help says what it does for the command it is on. (The tables' widths:
tests/test_reproduce_report.py; a class label's one spelling: tests/test_perception.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest
from support import cli, ok


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Path:
    """A store with one evaluate batch of a fixed process and no profile set."""
    db = tmp_path_factory.mktemp("plain") / "p.db"
    ok(cli(db, "evaluate", "--selector", "binary", "--runs", "1", "--trials", "1", "--workers", "1"))
    return db


@pytest.mark.parametrize("toml, message", [
    ("[learning]\nalfa = 0.2\n", "learning.alfa: unknown setting (did you mean learning.alpha?)"),
    ("[lerning]\nalpha = 0.2\n", "lerning: unknown section (did you mean 'learning'?)"),
    ("[world]\nalpha = 0.2\n", "world.alpha: unknown setting (did you mean learning.alpha?)"),  # the wrong table
    ("[world]\nzzzz = 1\n", "world.zzzz: unknown setting\n"),  # nothing near: no guess
])
def test_a_mistyped_config_key_gets_the_setting_it_is_near(tmp_path, toml, message) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(toml)
    result = cli(tmp_path / "none.db", "config", "show", "--config", str(path))
    assert result.exit_code == 2 and message in result.output, result.output


@pytest.mark.parametrize("args, message", [
    (["sweep", "s", "--grid", "learning.alfa=0.1,0.2"], "learning.alfa: no such setting (did you mean learning.alpha?)"),
    (["tune", "--param", "learning.alfa=0.1,0.2"], "unknown setting learning.alfa (did you mean learning.alpha?)"),
    (["evaluate", "--selector", "coordinted"], "unknown selector 'coordinted' (did you mean 'coordinated'? choose from"),
    (["simulate", "--process", "quantitive"], "unknown process 'quantitive' (did you mean 'quantitative'?"),
    (["runs", "list", "--status", "runing"], "unknown status 'runing' (did you mean 'running'?"),
    (["evaluate", "--selector", "zzz"], "unknown selector 'zzz' (choose from coordinated, "),
])
def test_a_mistyped_name_gets_the_one_it_is_near(plain, args, message) -> None:
    result = cli(plain, *args)
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output


def test_a_mistyped_study_or_profile_set_gets_the_stored_one_it_is_near(plain) -> None:
    for args in (["report", "--study", "evaluate-binary-s2"], ["runs", "list", "--study", "evaluate-binary-s2"]):
        result = cli(plain, *args)
        assert result.exit_code == 2 and "(did you mean 'evaluate-binary-s1'?)" in result.output, result.output


def test_a_list_that_matched_nothing_says_so_and_prints_no_table(plain) -> None:
    for args, line in ((["runs", "list", "--status", "running"], "no runs with status running"),
                       (["runs", "list", "--kind", "train", "--status", "failed"], "no runs of kind train with status failed"),
                       (["studies", "list", "--kind", "sweep"], "no studies or batches of kind sweep"),
                       (["profiles", "list"], "no profile sets")):
        result = ok(cli(plain, *args))
        assert result.stdout == "" and result.stderr.startswith(line), (args, result.output)
    as_json = ok(cli(plain, "runs", "list", "--status", "running", "--json"))
    assert as_json.stdout.strip() == "[]" and as_json.stderr == ""  # JSON as before: the empty list says it
    assert "no runs" not in ok(cli(plain, "runs", "list")).output  # a list that matched says nothing of the kind


def test_simulate_says_what_it_wrote(tmp_path) -> None:
    png, csv = tmp_path / "trial.png", tmp_path / "t.csv"
    result = ok(cli(tmp_path / "none.db", "simulate", "--seed", "3", "--process", "binary", "--render", str(png),
                    "--trajectory", str(csv)))
    lines = result.stdout.splitlines()
    assert lines[-1].startswith(f"wrote {png} (trial seed 3, ") and lines[-1].endswith(" KB)"), result.output
    steps = len(csv.read_text().splitlines()) - 1  # the header
    assert lines[-2] == f"wrote {csv} ({steps} physics steps of {lines[-1][len(f'wrote {png} ('):].split(', drawn')[0]})"
    as_json = ok(cli(tmp_path / "none.db", "simulate", "--seed", "3", "--process", "binary", "--render", str(png),
                     "--json"))
    assert as_json.stderr.startswith(f"wrote {png} ") and as_json.stdout.lstrip().startswith("{")  # stdout stays JSON


def test_evaluate_and_simulate_without_profiles_read_the_default_set_and_say_so(tmp_path) -> None:
    db = tmp_path / "d.db"
    said = "using profile set 'default' (the set `delibctl train` learns into without --profiles)"
    missing = cli(db, "simulate", "--selector", "coordinated")  # no store, no set: refused in one line
    assert missing.exit_code == 2 and missing.output.count("\n") == 1 and "error: no database" in missing.output
    ok(cli(db, "train", "--process", "binary", "--trials", "1", "--workers", "1"))  # learns into 'default'
    for args in (["evaluate", "--runs", "1", "--trials", "1", "--workers", "1"], ["simulate", "--selector", "coordinated"]):
        result = ok(cli(db, *args))
        assert said in result.stderr and said not in result.stdout, result.output
    typo = cli(db, "simulate", "--selector", "coordinated", "--profiles", "defualt")
    assert typo.exit_code == 2 and "no profile set named 'defualt' (did you mean 'default'?)" in typo.output, typo.output
    named = ok(cli(db, "evaluate", "--profiles", "default", "--runs", "1", "--trials", "1", "--name", "e2"))
    assert "using profile set" not in named.output
    fixed = ok(cli(db, "evaluate", "--selector", "binary", "--runs", "1", "--trials", "1", "--name", "e3"))
    assert "using profile set" not in fixed.output  # a fixed process reads no set


def test_each_commands_executor_help_says_what_it_runs(tmp_path) -> None:
    report = ok(cli(tmp_path / "x.db", "report", "--help")).output
    train = ok(cli(tmp_path / "x.db", "train", "--help")).output
    assert "figures are drawn" in " ".join(report.split()) and "trials run" not in " ".join(report.split())
    assert "Where the trials run" in " ".join(train.split())


def test_a_mistyped_study_for_robustness_decompose_or_resume_gets_the_stored_one(tmp_path) -> None:
    from support import TINY_STUDY

    db = tmp_path / "s.db"
    (tmp_path / "tiny.toml").write_text(TINY_STUDY)
    ok(cli(db, "reproduce", "--config", str(tmp_path / "tiny.toml"), "--name", "paper-s1", "--workers", "1"))
    for args in (["decompose", "--study", "paper-s2"], ["robustness", "--study", "paper-s2"],
                 ["reproduce", "--resume", "--name", "paper-s2"]):
        result = cli(db, *args)
        assert result.exit_code == 2 and "(did you mean 'paper-s1'?)" in result.output, (args, result.output)
        assert len(result.output.strip().splitlines()) == 1, result.output
