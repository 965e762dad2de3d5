"""The everyday loop (issue 11): --db anywhere, help texts, reports on what one ran, refusals."""

from __future__ import annotations

import json
import re

import pytest
import typer
from typer.testing import CliRunner

from delibctl.cli.app import app

runner = CliRunner()


def _commands() -> list[tuple[str, ...]]:
    """Every leaf command's path, e.g. ('profiles', 'show')."""
    found: list[tuple[str, ...]] = []
    stack: list[tuple[tuple[str, ...], object]] = [((), typer.main.get_command(app))]
    while stack:
        path, command = stack.pop()
        subs = getattr(command, "commands", None)
        if subs:
            stack.extend(((*path, name), sub) for name, sub in subs.items())
        else:
            found.append(path)
    return sorted(found)


def test_db_works_before_or_after_the_subcommand(tmp_path) -> None:
    db = str(tmp_path / "s.db")
    made = runner.invoke(app, ["train", "--process", "binary", "--trials", "1", "--workers", "1", "--json", "--db", db])
    assert made.exit_code == 0, made.output
    after = runner.invoke(app, ["runs", "list", "--json", "--db", db])
    before = runner.invoke(app, ["--db", db, "runs", "list", "--json"])
    assert after.exit_code == 0 and json.loads(after.output) == json.loads(before.output) != []
    # The option after the subcommand wins over the environment, like the one before it.
    env = runner.invoke(app, ["runs", "list", "--json", "--db", db], env={"DELIBCTL_DB": str(tmp_path / "none.db")})
    assert env.exit_code == 0 and json.loads(env.output) == json.loads(before.output)


def test_two_different_stores_on_one_line_are_refused(tmp_path) -> None:
    result = runner.invoke(app, ["--db", str(tmp_path / "a.db"), "runs", "list", "--db", str(tmp_path / "b.db")])
    assert result.exit_code == 2 and "two stores named" in result.output
    assert not (tmp_path / "a.db").exists() and not (tmp_path / "b.db").exists()


@pytest.mark.parametrize("path", _commands(), ids=" ".join)
def test_help_names_what_to_type_and_explains_every_option(path: tuple[str, ...]) -> None:
    result = runner.invoke(app, [*path, "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    text = result.output
    assert not re.search(r"<(int|float|str|path|list\[\w+\])>", text), text  # typer's type names
    assert not re.search(r"\{\w+\}", text), text  # no unformatted {placeholder}
    command = typer.main.get_command(app)
    for name in path:
        command = command.commands[name]  # type: ignore[attr-defined]
    for param in command.params:  # type: ignore[attr-defined]
        if param.param_type_name == "option":
            assert param.help, f"{' '.join(path)} {param.opts[0]} has no help"
    assert re.search(r"--db\s+PATH_OR_URL", text), text


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """A store with one train batch, one evaluate batch and one quick study."""
    db = str(tmp_path_factory.mktemp("everyday") / "e.db")
    for args in (["train", "--process", "binary", "--trials", "2"],
                 ["evaluate", "--selector", "binary", "--runs", "1", "--trials", "1", "--budget", "10"]):
        made = runner.invoke(app, ["--db", db, *args, "--workers", "1", "--json"])
        assert made.exit_code == 0, made.output
    return db


def _fingerprint(db: str) -> str:
    result = runner.invoke(app, ["--db", db, "db", "fingerprint", "--json"])
    assert result.exit_code == 0, result.output
    return result.output


REFUSALS = [
    # (arguments, what the one-line error must say)
    (["train", "--process", "binary", "--trials", "2"], "a batch named 'train-binary-s1' exists: pass --name"),
    (["train", "--resume", "train-binary-s1", "--trials", "5"],
     "--trials: batch 'train-binary-s1' was started with 2, not 5"),
    (["train", "--resume", "train-binary-s1", "--seed", "2"], "--seed: batch 'train-binary-s1' was started with 1, not 2"),
    (["train", "--resume", "train-binary-s1", "--profiles", "other"],
     "--profiles: batch 'train-binary-s1' was started with 'default', not 'other'"),
    (["train", "--resume", "train-binary-s1", "--process", "all"], "--process: batch 'train-binary-s1' was started with 'binary'"),
    (["train", "--resume", "train-binary-s1", "--alpha", "0.5"], "--alpha: batch 'train-binary-s1' was started with 0.3, not 0.5"),
    (["train", "--resume", "train-binary-s1", "--name", "x"], "--name: not with --resume"),
    (["evaluate", "--resume", "train-binary-s1"], "'train-binary-s1' is a train batch: `delibctl train --resume"),
    (["train", "--resume", "evaluate-binary-s1"], "'evaluate-binary-s1' is an evaluate batch"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--budget", "20"],
     "--budget: batch 'evaluate-binary-s1' was started with 10, not 20"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--selector", "random"],
     "--selector: batch 'evaluate-binary-s1' was started with 'binary', not 'random'"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--runs", "4"], "--runs: batch 'evaluate-binary-s1' was started with 1, not 4"),
    (["evaluate", "--selector", "binary", "--rule", "best"], "--rule: only for the coordinated selector"),
    (["evaluate", "--selector", "random", "--tolerance", "0.2"], "--tolerance: only for the coordinated selector"),
    (["evaluate", "--selector", "binary", "--profiles", "default"], "--profiles: only for the coordinated selector, or with --learn"),
    (["evaluate", "--selector", "coordinated", "--quality", "0.2"], "--quality: only with --rule quality"),
    (["evaluate", "--selector", "coordinated", "--rule", "best", "--tolerance", "0.2"], "--tolerance: only with --rule tolerance"),
    (["evaluate", "--selector", "coordinated", "--deadline-ms", "50"], "--deadline-ms: only with --rule deadline"),
]


@pytest.mark.parametrize(("args", "message"), REFUSALS, ids=[" ".join(a) for a, _ in REFUSALS])
def test_a_users_action_is_refused_not_silently_changed(store: str, args: list[str], message: str) -> None:
    before = _fingerprint(store)
    result = runner.invoke(app, ["--db", store, *args, "--workers", "1"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.output
    assert _fingerprint(store) == before  # nothing written


def test_resume_with_the_stored_options_given_again_is_fine(store: str) -> None:
    result = runner.invoke(app, ["--db", store, "train", "--resume", "train-binary-s1", "--trials", "2", "--seed", "1",
                                 "--process", "binary", "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output


def test_reproduce_resume_refuses_options_the_study_was_not_started_with(tmp_path) -> None:
    db = str(tmp_path / "r.db")
    small = ["--quick", "--runs", "1", "--trials", "1", "--train-trials", "2", "--workers", "1"]
    assert runner.invoke(app, ["--db", db, "reproduce", *small, "--json"]).exit_code == 0
    before = _fingerprint(db)
    other = tmp_path / "other.toml"
    other.write_text("[learning]\nalpha = 0.4\n", encoding="utf-8")
    for args, message in (
        (["--runs", "3"], "--runs: study 'quick-s1' was started with 1, not 3"),
        (["--runs", "1", "--tolerance", "0.3"], "--tolerance: study 'quick-s1' was started with 0.1, not 0.3"),
        (["--runs", "1", "--trials", "1", "--train-trials", "2", "--config", str(other)], "--config: study 'quick-s1' was started with another config (learning.alpha: 0.3 vs 0.4"),
        (["--name", "quick-s1", "--replicates", "2"], "--replicates: study 'quick-s1' was started with 1, not 2"),
    ):
        result = runner.invoke(app, ["--db", db, "reproduce", "--quick", "--resume", *args])
        assert result.exit_code == 2 and message in result.output, result.output
    assert runner.invoke(app, ["--db", db, "reproduce", *small]).output.count("error: study 'quick-s1' exists") == 1
    assert _fingerprint(db) == before
    again = runner.invoke(app, ["--db", db, "reproduce", "--resume", *small, "--json"])
    assert again.exit_code == 0, again.output
