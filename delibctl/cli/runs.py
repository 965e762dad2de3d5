"""``delibctl runs``: what has been run, with its status and results."""

from __future__ import annotations

import dataclasses
from typing import Optional

import typer

from delibctl.cli.common import fail, print_json, user_errors
from delibctl.cli.store_access import mark_stale_runs, open_store

app = typer.Typer(help="Recorded runs (train, evaluate, reproduce) and their status.", no_args_is_help=True)


def _info(run: object) -> dict:  # type: ignore[type-arg]
    data = dataclasses.asdict(run) if dataclasses.is_dataclass(run) else dict(vars(run))  # type: ignore[arg-type]
    data.pop("config_json", None)
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in data.items()}


@app.command("list")
def list_runs(
    ctx: typer.Context,
    study: Optional[str] = typer.Option(None, "--study", help="Only this batch's runs, or a study's (its batches STUDY:...)."),
    kind: Optional[str] = typer.Option(None, "--kind", help="Only runs of this kind: train, validate or evaluate."),
    status: Optional[str] = typer.Option(None, "--status", help="Only runs with this status: running, completed, interrupted or failed."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """All runs, newest last; a run whose process died shows as interrupted.

    A run still marked running whose heartbeat (every committed trial) is older than
    $DELIBCTL_STALE_S seconds (default 120) is marked interrupted first; `--resume` finishes it.
    """
    from delibctl.experiments.batch import BATCH_KINDS
    from delibctl.store.models import RUN_STATUSES

    if kind is not None and kind not in BATCH_KINDS:
        fail(f"--kind: unknown kind {kind!r} (choose from {', '.join(BATCH_KINDS)})")
    if status is not None and status not in RUN_STATUSES:
        fail(f"--status: unknown status {status!r} (choose from {', '.join(RUN_STATUSES)})")
    with user_errors():
        store = open_store(ctx, write=False)
        mark_stale_runs(store)  # a killed run shows as interrupted, not running forever
        runs = store.list_runs(kind=kind, study=study, status=status, parts=True)
        if study is not None and not runs and store.find_study(study) is None and not store.list_runs(study=study, parts=True):
            raise ValueError(f"no batch or study named {study!r} in this store")
    if as_json:
        print_json([_info(r) for r in runs])
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="runs")
    for col in ("id", "name", "kind", "selector", "status", "trials", "intercepted"):
        table.add_column(col)
    for r in runs:
        info = _info(r)
        table.add_row(str(info.get("id")), str(info.get("name")), str(info.get("kind")), str(info.get("selector")),
                      str(info.get("status")), f"{info.get('trials_done', '?')}/{info.get('trials_planned', '?')}",
                      str(info.get("interceptions", "?")))
    Console().print(table)


@app.command()
def show(ctx: typer.Context, run: str = typer.Argument(..., help="Run name or id."), as_json: bool = typer.Option(False, "--json")) -> None:
    """One run in full, with its configuration."""
    with user_errors():
        store = open_store(ctx, write=False)
        mark_stale_runs(store)
        info = store.get_run(run)
    data = _info(info)
    if dataclasses.is_dataclass(info):
        data["config"] = info.config  # type: ignore[attr-defined]
    if as_json:
        print_json(data)
        return
    from rich.console import Console
    from rich.pretty import Pretty

    Console().print(Pretty(data))
