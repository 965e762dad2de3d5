"""What the test files share: the CLI run in process against a store, its success, and rows
read from either kind of store through SQLAlchemy (never a second copy in each file).

``import`` it as ``from support import cli, ok, run_ok, rows`` (tests/ is on the path, as for
faultlib and conftest). A test that must go around the store on purpose (spoiling a file to
see ``db check`` catch it, a WAL checkpoint before comparing bytes) uses sqlite3 itself and
says why.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from click.testing import Result
from typer.testing import CliRunner

from delibctl.cli.app import app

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
