"""The ``delibctl`` command line: one module per command group, joined here (Typer style)."""

from __future__ import annotations

import signal
from typing import Optional

import typer

from delibctl.version import __version__
from delibctl.cli import aslib as aslib_cmd
from delibctl.cli import bookkeeping as bookkeeping_cmd
from delibctl.cli import config_cmd
from delibctl.cli import db as db_cmd
from delibctl.cli import decompose as decompose_cmd
from delibctl.cli.group import OneLineErrors, click_module
from delibctl.cli import profiles as profiles_cmd
from delibctl.cli import runs as runs_cmd
from delibctl.cli import studies as studies_cmd
from delibctl.cli.experiment_cmds import evaluate, train
from delibctl.cli.simulate import simulate
from delibctl.cli import robustness as robustness_cmd
from delibctl.cli import ope as ope_cmd
from delibctl.cli import policies as policies_cmd
from delibctl.cli import seeds as seeds_cmd
from delibctl.cli import sensitivity as sensitivity_cmd
from delibctl.cli import sweep as sweep_cmd
from delibctl.cli import tune as tune_cmd
from delibctl.cli import ui as ui_cmd

app = typer.Typer(
    name="delibctl",
    help=(
        "Deliberative coordination for a goalie robot (after Ulam, 'The Coordination of "
        "Deliberative Reasoning in a Mobile Robot'). Every 200 ms the goalie classifies what it "
        "sees into one of 216 problem classes, picks one of three ball predictors (binary, "
        "qualitative, quantitative) and a time budget, and learns from how far its plan misses "
        "the ball the process profiles Q(class, process, budget) it uses to choose. Experience is kept in "
        "a SQLite store (./delibctl.db unless --db or DELIBCTL_DB says otherwise)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help, the same in a terminal, a pipe and a test
    cls=OneLineErrors,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"delibctl {__version__}")
        raise typer.Exit()


DB_HELP = "Experience store: a SQLite file path or any SQLAlchemy URL (default ./delibctl.db, or $DELIBCTL_DB)."


@app.callback()
def main_callback(
    ctx: typer.Context,
    db: Optional[str] = typer.Option(None, "--db", envvar="DELIBCTL_DB", metavar="PATH_OR_URL", help=DB_HELP),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    given = ctx.get_parameter_source("db") == click_module("core").ParameterSource.COMMANDLINE
    ctx.obj = {"db": db, "db_given": given}


app.command(help=simulate.__doc__)(simulate)
app.command()(train)
app.command()(evaluate)
app.add_typer(profiles_cmd.app, name="profiles")
app.add_typer(runs_cmd.app, name="runs")
app.add_typer(studies_cmd.app, name="studies")
app.add_typer(bookkeeping_cmd.app, name="batches")
app.add_typer(db_cmd.app, name="db")
app.add_typer(config_cmd.app, name="config")
app.add_typer(aslib_cmd.app, name="aslib")
tune_cmd.register(app)
robustness_cmd.register(app)
decompose_cmd.register(app)
sweep_cmd.register(app)
policies_cmd.register(app)
ope_cmd.register(app)
sensitivity_cmd.register(app)
seeds_cmd.register(app)
ui_cmd.register(app)

try:  # reproduce and report arrive with the experiments issue
    from delibctl.cli.reproduce import register as _register_reproduce

    _register_reproduce(app)
except ImportError:  # pragma: no cover
    pass


def _subcommand_db(ctx: typer.Context, value: Optional[str]) -> None:
    """``--db`` given after the subcommand: the same store as before it (which wins over
    $DELIBCTL_DB); two different stores named on one command line are a mistake."""
    if value is None:
        return
    root = ctx.find_root()
    obj = root.obj if isinstance(root.obj, dict) else {}
    if obj.get("db_given") and obj.get("db") != value:
        raise typer.BadParameter(f"two stores named: --db {obj['db']} before the subcommand, --db {value} after it")
    root.obj = {**obj, "db": value, "db_given": True}


def _db_parameter() -> object:
    """The click parameter of a subcommand's ``--db`` (built by typer, as every other option)."""
    probe = typer.Typer()

    @probe.command()
    def _probe(db: Optional[str] = typer.Option(None, "--db", metavar="PATH_OR_URL", help=DB_HELP,
                                                  callback=_subcommand_db)) -> None:  # pragma: no cover
        pass

    param = typer.main.get_command(probe).params[0]
    param.expose_value = False  # the commands read the store from the root context, not an argument
    return param


OneLineErrors.shared_parameters = (_db_parameter,)


def main() -> None:
    # Around the command (whose SIGINT and SIGTERM signals.stop_signals turns into one line and
    # 128 + N): a Ctrl-C while the command line is parsed or the process exits is moot and
    # passed over, and SIGTERM ends the process at once, as by default; neither prints a
    # traceback. A SIGINT ignored from the start (a script's background job) stays ignored.
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, lambda _signum, _frame: None)
    app()
