"""``delibctl runs``: what has been run, with its status and results."""

from __future__ import annotations

from typing import Any, Optional

import typer

from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import print_json, say_none_listed
from delibctl.cli.store_access import mark_stale_runs, open_store
from delibctl.parsing import did_you_mean, unknown
from delibctl.report.run_facts import row_chain, run_facts, run_lines, run_record

app = typer.Typer(help="Recorded runs (train, evaluate, reproduce) and their status.", no_args_is_help=True)


DEFAULT_LIMIT = 30


def newest(items: list, n: Optional[int]) -> list:  # type: ignore[type-arg]
    """The newest ``n`` items (all for None or 0), oldest first."""
    return items if not n else items[-n:]


def hidden_note(hidden: int, what: str) -> None:
    if hidden > 0:
        typer.echo(f"{hidden} older {what} not shown (--limit 0 shows all)", err=True)


def check_tags(tags: Optional[list[str]]) -> None:
    """--tag values: key=value, a key or a word (one clear line otherwise)."""
    from delibctl.store.records import parse_tag

    for t in tags or ():
        try:
            parse_tag(t)
        except ValueError as exc:
            fail(f"--tag: {exc}")


TAGS_WIDTH = 24


def tags_cell(info: Any) -> str:
    """A row's tags in one short cell ("-": none), cut with an ellipsis past TAGS_WIDTH."""
    text = " ".join(info.tag_labels) or "-"
    return text if len(text) <= TAGS_WIDTH else text[: TAGS_WIDTH - 1] + "…"


@app.command("list")
def list_runs(
    ctx: typer.Context,
    study: Optional[str] = typer.Option(None, "--study", help="Only this batch's runs, or a study's (its batches STUDY:...)."),
    kind: Optional[str] = typer.Option(None, "--kind", help="Only runs of this kind: train, validate or evaluate."),
    status: Optional[str] = typer.Option(None, "--status", help="Only runs with this status: running, completed, interrupted or failed."),
    limit: Optional[int] = typer.Option(None, "--limit", help=f"Show the newest N runs; 0: all (default {DEFAULT_LIMIT} in a table, all with --json)."),
    tag: Optional[list[str]] = typer.Option(None, "--tag", metavar="TAG", help="Only runs whose batch (or what it belongs to) has this tag: key=value, a key or a word."),
    show_all: bool = typer.Option(False, "--all", help="Runs of archived batches and studies too."),
    archived: bool = typer.Option(False, "--archived", help="Only runs of archived batches and studies."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Runs, newest last; a run whose process died shows as interrupted.

    A run still marked running whose heartbeat (every committed trial) is older than
    $DELIBCTL_STALE_S seconds (default 120) is marked interrupted first; `--resume` finishes it.
    `delibctl studies list` shows one line per study or batch instead.
    """
    from delibctl.store.records import shown_row  # here: the store package loads SQLAlchemy, which --help must not
    from delibctl.experiments.batch import BATCH_KINDS
    from delibctl.store.models import RUN_STATUSES

    if kind is not None and kind not in BATCH_KINDS:
        fail(f"--kind: {unknown('kind', kind, BATCH_KINDS)}")
    if status is not None and status not in RUN_STATUSES:
        fail(f"--status: {unknown('status', status, RUN_STATUSES)}")
    if limit is not None and limit < 0:
        fail(f"--limit: must be >= 0, got {limit}")
    check_tags(tag)
    with user_errors():
        store = open_store(ctx, write=False)
        mark_stale_runs(store)  # a killed run shows as interrupted, not running forever
        runs = store.list_runs(kind=kind, study=study, status=status, parts=True)
        if study is not None and not runs and store.find_study(study) is None and not store.list_runs(study=study, parts=True):
            hint = did_you_mean(study, [s.name for s in store.list_studies()])
            raise ValueError(f"no batch or study named {study!r} in this store{hint}")
        studies = {i.name: i for i in store.list_studies()}
    # A batch named with --study is shown even when archived.
    runs = [r for r in runs if shown_row(row_chain(studies, r.study), tag, show_all or study is not None, archived)]
    shown = newest(runs, DEFAULT_LIMIT if limit is None and not as_json else limit)
    if not runs and not as_json:  # --json: the empty list says it
        say_none_listed("runs", study and f"in {study!r}", kind and f"of kind {kind}",
                        status and f"with status {status}")
    if as_json:
        print_json([run_record(r) for r in shown])
        return
    from delibctl.cli.tables import show_table

    # Grouped by batch, a run named by its part of the batch's name: fits 80 columns uncut.
    batches: dict[str, list] = {}  # type: ignore[type-arg]
    for r in shown:
        batches.setdefault(r.study or "-", []).append(r)
    for batch, members in batches.items():
        tags = " ".join(t for i in row_chain(studies, members[0].study) for t in i.tag_labels)
        show_table(f"{members[0].kind} batch {batch}" + (f" · tags: {tags}" if tags else ""), ("id", "run", "status", "trials", "intercepted %"), [
            (str(r.id), r.name.removeprefix(f"{batch}/") or r.name, r.status, f"{r.trials_done}/{r.trials_planned}",
             f"{100 * r.interceptions / r.trials_done:.1f}" if r.trials_done else "-") for r in members])
    hidden_note(len(runs) - len(shown), "runs")


@app.command()
def show(ctx: typer.Context, run: str = typer.Argument(..., help="Run name or id."), as_json: bool = typer.Option(False, "--json")) -> None:
    """One run: what it is, its progress and the settings it ran with (--json: everything)."""
    with user_errors():
        store = open_store(ctx, write=False)
        mark_stale_runs(store)
        data = run_facts(store, store.get_run(run))
    if as_json:
        print_json(data)
        return
    typer.echo("\n".join(run_lines(data)))
