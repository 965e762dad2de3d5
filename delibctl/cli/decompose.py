"""``delibctl decompose``: where perfect prediction's lead over always-quantitative comes from."""

from __future__ import annotations

from typing import Any, Optional

import typer

from delibctl.cli.batches import run_batches
from delibctl.cli.checks import check_counts, check_workers
from delibctl.cli.errors import user_errors
from delibctl.cli.output import print_json
from delibctl.cli.store_access import command_line, open_store


def decompose(
    ctx: typer.Context,
    study: str = typer.Option(..., "--study", metavar="NAME",
                              help="A reproduce study or group of replicates with always-quantitative and perfect evaluated."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Evaluation runs per replicate of each step (default: the study's; "
                                                             "the first R of its runs)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print the decomposition as JSON."),
) -> None:
    """Take perfect prediction's lead over always-quantitative (its largest budget, the paper's control)
    apart on a study's experiment-2 scenes: + no delay (time model "free"), + the exact
    collision law, + chains of 5 collisions, and the rest; each step paired run for run with
    the one before. The three steps in between are recorded as STUDY:decomposition:KEY
    batches; rerun to finish an interrupted decomposition. `delibctl report` shows it too."""
    check_counts(("--runs", runs))
    check_workers(workers)
    with user_errors() as on_interrupt:
        from delibctl.experiments import decomposition as dc
        from delibctl.experiments.executor import make_executor
        from delibctl.experiments.summary import study_summary

        with open_store(ctx, write=False) as store:  # a missing store is an error, not a new empty one
            dc.plan(store, study, runs)  # bad input is refused before anything is written
        with open_store(ctx, write=True) as store:
            batches = [b for b in dc.plan(store, study, runs) if not dc.finished(store, b)]
            again = command_line(ctx, "decompose", "--study", study, *(("--runs", str(runs)) if runs is not None else ()))
            if batches:
                with make_executor(workers) as executor:
                    run_batches(store, batches, executor, f"decompose {study}", again, on_interrupt, quiet=as_json,
                                what=f" of the decomposition of study {study!r}")
            summary = study_summary(store, study, robustness=False)
    table: dict[str, Any] = summary["decomposition"]
    if as_json:
        print_json(table)
        return
    from delibctl.cli.tables import show_table
    from delibctl.report.build import DECOMPOSITION_COLUMNS, decomposition_rows

    show_table(f"where perfect prediction's lead comes from on {study}'s scenes "
               f"({table['runs']} paired runs)", DECOMPOSITION_COLUMNS, decomposition_rows(table))
    typer.echo(f"recorded; `delibctl report --study {study}` shows it")


def register(app: typer.Typer) -> None:
    app.command()(decompose)
