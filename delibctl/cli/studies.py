"""``delibctl studies``: what is stored, one line per thing `report --study` accepts."""

from __future__ import annotations

from typing import Optional

import typer

from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import print_json, say_none_listed
from delibctl.cli.runs import DEFAULT_LIMIT, hidden_note, newest
from delibctl.cli.store_access import open_store
from delibctl.registry import STUDY_KINDS, choices_help
from delibctl.parsing import unknown

app = typer.Typer(help="Studies, groups of replicates and one's own train/evaluate batches.", no_args_is_help=True)


@app.command("list")
def list_studies(
    ctx: typer.Context,
    kind: Optional[str] = typer.Option(None, "--kind", help=f"Only this kind: {choices_help(STUDY_KINDS.names)}."),
    limit: Optional[int] = typer.Option(None, "--limit", help=f"Show the newest N; 0: all (default {DEFAULT_LIMIT} in a table, all with --json)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Everything `delibctl report --study NAME` can report, newest last."""
    from delibctl.experiments.subjects import listing
    from delibctl.kinds.base import kind_of

    if kind is not None and kind not in STUDY_KINDS:
        fail(f"--kind: {unknown('kind', kind, STUDY_KINDS.names())}")
    if limit is not None and limit < 0:
        fail(f"--limit: must be >= 0, got {limit}")
    with user_errors():
        with open_store(ctx, write=False) as store:
            subjects = [s for s in listing(store) if kind is None or s.kind == kind]
            shown = newest(subjects, DEFAULT_LIMIT if limit is None and not as_json else limit)
            rows = [(s, kind_of(s.kind).contents(store, store.get_study(s.name))) for s in shown]
    if not subjects and not as_json:  # --json: the empty list says it
        say_none_listed("studies or batches", kind and f"of kind {kind}")
    if as_json:
        print_json([{"name": s.name, "kind": s.kind, "status": s.status, "created": s.created, "contents": c}
                    for s, c in rows])
        return
    if not rows:
        return
    from delibctl.cli.tables import show_table

    show_table("stored (report any with `delibctl report --study NAME`)", ("name", "kind", "status", "started", "contents"),
               [(s.name, s.kind, s.status, s.created.replace("T", " "), c) for s, c in rows])
    hidden_note(len(subjects) - len(shown), "entries")
