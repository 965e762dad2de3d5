"""``delibctl batches``: a researcher's bookkeeping of what is stored (issue 28).

Rename, delete, archive and unarchive a batch or study; tag it and note it. Each command is
one transaction of the store (delibctl/store/bookkeeping.py says what each refuses); none
creates a store.
"""

from __future__ import annotations

from typing import Optional

import typer

from delibctl.cli.errors import fail, user_errors
from delibctl.cli.store_access import open_store

app = typer.Typer(help="Rename, delete, archive, tag and note batches and studies.", no_args_is_help=True)

_NAME = typer.Argument(..., help="A batch or study (see `delibctl studies list --all`).")
_NAMES = typer.Argument(..., help="Batches or studies (see `delibctl studies list --all`).")


@app.command()
def rename(ctx: typer.Context, name: str = _NAME, new: str = typer.Argument(..., help="Its new name.")) -> None:
    """Rename a batch and its runs (not a part of a study, nor a row with parts; not while it runs)."""
    from delibctl.cli.checks import check_name

    check_name("NEW", new)
    with user_errors():
        open_store(ctx, write=False).rename_study(name, new)
    typer.echo(f"renamed {name!r} to {new!r}")


@app.command()
def delete(
    ctx: typer.Context,
    names: list[str] = _NAMES,
    with_profiles: bool = typer.Option(False, "--with-profiles",
                                       help="Also delete the profile sets these runs learnt into."),
    yes: bool = typer.Option(False, "--yes", help="Do not ask for confirmation."),
) -> None:
    """Delete batches or studies with all their parts, runs, trials and samples.

    Refused for a part alone (delete what it belongs to), while a run of it runs, and for the
    runs a profile set was learnt from unless --with-profiles deletes the set too.
    """
    with user_errors():
        store = open_store(ctx, write=False)
        for name in names:
            store.get_study(name)  # an unknown name: said before asking
        if not yes and not typer.confirm(f"delete {', '.join(map(repr, names))} and everything in it?", default=False):
            fail("nothing deleted", code=1)
        gone = store.delete_studies(names, with_profiles=with_profiles)
    sets = f" and profile set(s) {', '.join(gone['profile_sets'])}" if gone["profile_sets"] else ""
    typer.echo(f"deleted {len(gone['studies'])} batch/study row(s) ({', '.join(gone['studies'])}), "
               f"{len(gone['runs'])} run(s){sets}")
    if gone.get("materialised"):
        typer.echo(f"copied their trials into {len(gone['materialised'])} run(s) that read them: "
                   + ", ".join(gone["materialised"]))


def _archive(ctx: typer.Context, names: list[str], archived: bool) -> None:
    with user_errors():
        store = open_store(ctx, write=False)
        for name in names:
            store.archive_study(name, archived)
    what = "archived (hidden from lists; `studies list --all` shows them)" if archived else "unarchived"
    typer.echo(f"{', '.join(map(repr, names))} {what}")


@app.command()
def archive(ctx: typer.Context, names: list[str] = _NAMES) -> None:
    """Hide batches or studies from `studies list` and `runs list` (--all shows them); undo with unarchive."""
    _archive(ctx, names, True)


@app.command()
def unarchive(ctx: typer.Context, names: list[str] = _NAMES) -> None:
    """Show archived batches or studies in the default lists again."""
    _archive(ctx, names, False)


@app.command()
def tag(ctx: typer.Context, name: str = _NAME,
        tags: list[str] = typer.Argument(..., help="key=value or a word; a key given again is replaced.")) -> None:
    """Tag a batch or study (`studies list --tag X` and `runs list --tag X` filter on them)."""
    from delibctl.store.records import parse_tag

    try:
        parsed = dict(parse_tag(t) for t in tags)
    except ValueError as exc:
        fail(str(exc))
    with user_errors():
        open_store(ctx, write=False).tag_study(name, add=parsed)
    typer.echo(f"tagged {name!r}: {' '.join(tags)}")


@app.command()
def untag(ctx: typer.Context, name: str = _NAME,
          keys: list[str] = typer.Argument(..., help="The keys (or words) to remove.")) -> None:
    """Remove tags from a batch or study."""
    with user_errors():
        open_store(ctx, write=False).tag_study(name, remove=[k.partition("=")[0] for k in keys])
    typer.echo(f"untagged {name!r}: {' '.join(keys)}")


@app.command()
def note(ctx: typer.Context, name: str = _NAME,
         text: Optional[str] = typer.Argument(None, help="The note; empty (\"\") removes it."),
         ) -> None:
    """Write a note on a batch or study (shown by `runs show` and the report); without TEXT, print it."""
    with user_errors():
        store = open_store(ctx, write=False)
        if text is None:
            typer.echo(store.get_study(name).note or "(no note)")
            return
        store.note_study(name, text)
    typer.echo(f"note on {name!r} {'removed' if not text else 'written'}")
