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
