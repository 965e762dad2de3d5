"""``delibctl db``: the store's schema and health."""

from __future__ import annotations

import typer

from delibctl.cli.common import user_errors

app = typer.Typer(help="The experience store's schema: upgrade it after installing a newer delibctl.", no_args_is_help=True)


@app.command()
def upgrade(ctx: typer.Context) -> None:
    """Bring the database to this version's schema (a backup copy is made first)."""
    with user_errors():
        from delibctl.store.storage import resolve_url, upgrade as do_upgrade

        url = resolve_url((ctx.find_root().obj or {}).get("db"))
        backup = do_upgrade(url)
    typer.echo(f"upgraded {url} (backup: {backup})" if backup else f"{url} is already at this version's schema")
