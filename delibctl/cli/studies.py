"""``delibctl studies``: what is stored, one line per thing `report --study` accepts."""

from __future__ import annotations

from typing import Optional

import typer

from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import print_json, say_none_listed
from delibctl.cli.runs import DEFAULT_LIMIT, check_tags, hidden_note, newest, tags_cell
from delibctl.cli.store_access import mark_stale_runs, open_store
from delibctl.cli.helptext import KIND_CHOICES
from delibctl.registry import STUDY_KINDS
from delibctl.parsing import unknown

app = typer.Typer(help="Studies, groups of replicates and one's own train/evaluate batches.", no_args_is_help=True)


@app.command("list")
def list_studies(
    ctx: typer.Context,
    kind: Optional[str] = typer.Option(None, "--kind", help=f"Only this kind: {KIND_CHOICES}."),
    limit: Optional[int] = typer.Option(None, "--limit", help=f"Show the newest N; 0: all (default {DEFAULT_LIMIT} in a table, all with --json)."),
    tag: Optional[list[str]] = typer.Option(None, "--tag", metavar="TAG", help="Only those with this tag (key=value, a key or a word); give it again for all of several."),
    show_all: bool = typer.Option(False, "--all", help="Archived ones too (`delibctl batches archive`)."),
    archived: bool = typer.Option(False, "--archived", help="Only archived ones."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Everything `delibctl report --study NAME` can report, newest last (not archived ones: --all)."""
    from delibctl.experiments.subjects import listing
    from delibctl.kinds.base import kind_of
    from delibctl.store.records import shown_row

    if kind is not None and kind not in STUDY_KINDS:
        fail(f"--kind: {unknown('kind', kind, STUDY_KINDS.names())}")
    if limit is not None and limit < 0:
        fail(f"--limit: must be >= 0, got {limit}")
    check_tags(tag)
    with user_errors():
        with open_store(ctx, write=False) as store:
            mark_stale_runs(store)  # a batch whose process died shows as interrupted
            infos = {i.name: i for i in store.list_studies(top=True)}
            subjects = [s for s in listing(store) if (kind is None or s.kind == kind)
                        and shown_row(infos[s.name], tag, show_all, archived)]
            shown = newest(subjects, DEFAULT_LIMIT if limit is None and not as_json else limit)
            rows = [(s, infos[s.name], kind_of(s.kind).contents(store, infos[s.name])) for s in shown]
    if not subjects and not as_json:  # --json: the empty list says it
        say_none_listed("studies or batches", kind and f"of kind {kind}")
    if as_json:
        print_json([{"name": s.name, "kind": s.kind, "status": s.status, "created": s.created, "contents": c,
                     "tags": i.tag_labels, "note": i.note, "archived": i.archived_at is not None}
                    for s, i, c in rows])
        return
    if not rows:
        return
    from delibctl.cli.tables import show_table

    show_table("stored (report any with `delibctl report --study NAME`)",
               ("name", "kind", "status", "started", "contents", "tags"),
               [(s.name, s.kind, s.status, s.created.replace("T", " "), c, tags_cell(i)) for s, i, c in rows])
    hidden_note(len(subjects) - len(shown), "entries")
    if not (show_all or archived):
        hidden = sum(1 for i in infos.values() if i.archived_at is not None)
        if hidden:
            typer.echo(f"{hidden} archived not shown (--all shows them)", err=True)
