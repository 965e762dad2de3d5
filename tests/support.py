"""What the test files share: the CLI run in process against a store, its success, and rows
read from either kind of store through SQLAlchemy (never a second copy in each file).

``import`` it as ``from support import cli, ok, run_ok, rows`` (tests/ is on the path, as for
faultlib and conftest). A test that must go around the store on purpose (spoiling a file to
see ``db check`` catch it, a WAL checkpoint before comparing bytes) uses sqlite3 itself and
says why.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import typer
import typer.main
import typer.testing
from typer.testing import CliRunner, Result

from delibctl.cli.app import app


def _structure(app: typer.Typer) -> tuple[Any, ...]:
    """What typer builds a click command from that a test could change: the commands and groups."""
    return (len(app.registered_commands), app.registered_callback is not None,
            tuple(_structure(group.typer_instance) for group in app.registered_groups if group.typer_instance))


def command_paths(*, leaves_only: bool) -> list[tuple[str, ...]]:
    """Every command of the CLI as the words a user types, e.g. ('profiles', 'show'), sorted;
    with ``leaves_only`` False, the groups too (() is the root)."""
    found: list[tuple[str, ...]] = []
    stack: list[tuple[tuple[str, ...], Any]] = [((), typer.main.get_command(app))]
    while stack:
        path, command = stack.pop()
        subs = getattr(command, "commands", None)
        if subs:
            stack.extend(((*path, name), sub) for name, sub in subs.items())
        if not (subs and leaves_only):
            found.append(path)
    return sorted(found)


def build_commands_once() -> None:
    """Make typer's ``CliRunner.invoke`` build an app's click command once, not on every call.

    typer rebuilds the whole command tree from the app's functions on each invoke (35 ms for
    delibctl's, some 2,000 times a suite run: ~70 CPU-s). The tree is a function of the app's
    registered commands and groups, so it is kept per app and rebuilt when those change (a test
    registering a command). Click commands are reusable: every invoke makes its own context,
    as the console script's one call does. Called once, by conftest.py."""
    if getattr(typer.testing, "_delibctl_once", False):
        return
    build = typer.testing._get_command
    built: dict[int, tuple[tuple[Any, ...], Any]] = {}

    def command_of(app: typer.Typer) -> Any:
        key = _structure(app)
        hit = built.get(id(app))
        if hit is None or hit[0] != key:
            hit = built[id(app)] = (key, build(app))
        return hit[1]

    typer.testing._get_command = command_of  # type: ignore[assignment]
    typer.testing._delibctl_once = True  # type: ignore[attr-defined]


runner = CliRunner()

# The ASlib scenario the selection tests use, copied with its citation (tests/data/aslib/).
CSP_SCENARIO = Path(__file__).parent / "data" / "aslib" / "CSP-Minizinc-Time-2016"

# A study small enough to run in a test: every part of it runs (training with a snapshot,
# validation, every selector over two runs), just briefly.
TINY_STUDY = """[experiment]
train_trials = 4
block_trials = 2
early_checkpoints = [1]
validation_trials = 2
runs = 2
trials = 2
"""


def cli(db: Path | str, *args: str) -> Result:
    """``delibctl --db DB ARGS...`` in this process."""
    return runner.invoke(app, ["--db", str(db), *args])


def ok(result: Result) -> Result:
    """``result``, having succeeded (else the test fails with its output)."""
    assert result.exit_code == 0, result.output
    return result


def run_ok(db: Path | str, *args: str) -> Result:
    return ok(cli(db, *args))


def rows(db: Path | str, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
    """The rows of ``sql`` (``?`` placeholders) on a SQLite file or a server's URL."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.pool import NullPool

    for k in range(len(params)):
        sql = sql.replace("?", f":p{k}", 1)
    url = f"sqlite:///{db}" if isinstance(db, Path) else db
    engine = create_engine(url, poolclass=NullPool)  # no connection left open after the test
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql), {f"p{k}": v for k, v in enumerate(params)})]
    finally:
        engine.dispose()


def any_toml_value(value: Any) -> str:
    """``value`` as TOML text, whatever it is: NaN and the infinities too, which
    ``delibctl.config.toml_value`` (the writer of valid configs) rightly refuses. For tests that
    hand a command a bad or edge value through ``--config``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):  # a TOML basic string: JSON's escapes, plus DEL (TOML refuses it raw)
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(any_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {any_toml_value(v)}" for k, v in value.items()) + "}"
    return str(value)
