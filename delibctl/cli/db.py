"""``delibctl db``: the store's schema and health."""

from __future__ import annotations

import typer

from delibctl.cli.common import EXIT_FAILED, fail, print_json, user_errors

app = typer.Typer(
    help=(
        "The experience store's schema and health. `upgrade` brings an older store to this "
        "delibctl's schema (a backup copy is made first); `check` verifies the file and the "
        "project's invariants. Downgrades are refused: to go back, restore the backup that "
        "`upgrade` made (<file>.bak-<revision>-<UTC time>). `fingerprint` digests the results, to "
        "compare two stores."
    ),
    no_args_is_help=True,
)


@app.command()
def upgrade(ctx: typer.Context) -> None:
    """Bring the database to this version's schema (a backup copy is made first)."""
    with user_errors() as on_interrupt:
        from delibctl.store.storage import resolve_url
        from delibctl.store.storage import upgrade as do_upgrade

        from delibctl.store.storage import sqlite_path, stored_revision
        from sqlalchemy.engine import make_url

        url = resolve_url((ctx.find_root().obj or {}).get("db"))
        on_interrupt.say = lambda: _interrupted_upgrade(ctx, url)
        shown = url if sqlite_path(url) is not None else make_url(url).render_as_string(hide_password=True)
        before = stored_revision(url) if sqlite_path(url) is None else None
        backup = do_upgrade(url)
    if backup is not None:
        typer.echo(f"upgraded {shown} (backup: {backup})")
    elif sqlite_path(url) is None and before != stored_revision(url):
        # A server database is not a file to copy; alembic's PostgreSQL DDL is transactional,
        # so the upgrade committed whole or (interrupted, failed) left the store as it was.
        typer.echo(f"upgraded {shown} from revision {before} (no file backup of a server database: "
                   "the upgrade ran as one transaction; back it up with the server's tools, e.g. pg_dump)")
    else:
        typer.echo(f"{shown} is already at this version's schema")


def _interrupted_upgrade(ctx: typer.Context, url: str) -> str:
    """The line of a ``db upgrade`` a signal stopped: where the store is (the upgrade is one
    transaction: all of it or none)."""
    from delibctl.cli.store_access import command_line
    from delibctl.store.storage import head_revision, stored_revision

    revision = stored_revision(url)
    if revision == head_revision():
        return f"interrupted: the upgrade had finished (the store is at revision {revision})"
    return (f"interrupted: nothing was upgraded (the store is still at revision {revision}); "
            f"upgrade with: {command_line(ctx, 'db', 'upgrade')}")


@app.command()
def check(ctx: typer.Context, as_json: bool = typer.Option(False, "--json", help="Print the findings as JSON.")) -> None:
    """Verify the store: SQLite's integrity check, whole trials, finite numbers, profiles = replay of samples.

    Exit code 0 when everything holds, 1 with one `error:` line per violation otherwise. What is
    checked is listed in delibctl/store/check.py and docs/fault-suite.md. Reads only.
    """
    with user_errors():
        from delibctl.store.check import check_database
        from delibctl.store.storage import resolve_url

        report = check_database(resolve_url((ctx.find_root().obj or {}).get("db")))
    if as_json:
        print_json(report.as_dict())
    else:
        for note in report.notes:
            typer.echo(f"note: {note}")
        if report.ok:
            c = report.counts
            typer.echo(
                f"ok: {report.where}: {'integrity_check ok; ' if report.file_checked else ''}{c.get('runs', 0)} runs, {c.get('trials', 0)} trials, "
                f"{c.get('samples', 0)} samples whole; {len(report.checked_sets)} of {c.get('profile_sets', 0)} "
                "profile sets equal a replay of their samples"
            )
    for violation in report.violations:
        typer.echo(f"error: {violation}", err=True)
    if not report.ok:
        raise typer.Exit(EXIT_FAILED)


@app.command()
def fingerprint(ctx: typer.Context, as_json: bool = typer.Option(False, "--json", help="Print the digests as JSON.")) -> None:
    """Digests of the stored results, to compare stores: equal when they hold the same results.

    Every trial, sample, profile, snapshot entry and run by names and values, without row ids,
    timestamps or wall-clock compute times: two stores built by the same commands and seeds
    with the same installation match, whatever the number of workers. Reads only.
    """
    with user_errors():
        from delibctl.cli.store_access import open_store
        from delibctl.store.fingerprint import fingerprint as digest

        with open_store(ctx, write=False) as store:
            found = digest(store.stored_results())
    if as_json:
        print_json(found)
        return
    for name, table in found["tables"].items():
        typer.echo(f"{name:<10} {table['rows']:>9} rows  {table['sha256']}")
    typer.echo(f"{'all':<10} {'':>14}  {found['sha256']}")


@app.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def downgrade(ctx: typer.Context) -> None:
    """Refused: delibctl never downgrades a store; restore the backup `db upgrade` made instead."""
    fail("downgrades are not supported: restore the backup `delibctl db upgrade` made "
         "(<file>.bak-<revision>-<UTC time>) with an older delibctl")
