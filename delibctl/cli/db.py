"""``delibctl db``: the store's schema and health."""

from __future__ import annotations

import typer

from delibctl.cli.errors import EXIT_FAILED, fail, user_errors
from delibctl.cli.output import print_json

app = typer.Typer(
    help=(
        "The experience store's schema and health. `upgrade` brings an older store to this "
        "delibctl's schema (a backup copy is made first); `check` verifies the file and the "
        "project's invariants. Downgrades are refused: to go back, restore the backup that "
        "`upgrade` made (<file>.bak-<revision>-<UTC time>). `fingerprint` digests the results, to "
        "compare two stores. `merge` copies the studies of another store (e.g. one computed on a "
        "cluster node's local disk) into this one."
    ),
    no_args_is_help=True,
)


@app.command()
def upgrade(ctx: typer.Context) -> None:
    """Bring the database to this version's schema (a backup copy is made first)."""
    with user_errors() as on_interrupt:
        from delibctl.store.engine import resolve_url
        from delibctl.store.versions import upgrade as do_upgrade

        from delibctl.store.engine import sqlite_path
        from delibctl.store.versions import stored_revision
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
    from delibctl.store.versions import head_revision, stored_revision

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
        from delibctl.store.engine import resolve_url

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


@app.command()
def merge(
    ctx: typer.Context,
    source: str = typer.Argument(..., metavar="SOURCE", help="The store to copy from: a SQLite path or a SQLAlchemy URL (opened read-only)."),
    prefix: str = typer.Option("", "--prefix", help="Put P in front of every copied study, run and profile-set name, so none can clash."),
    as_json: bool = typer.Option(False, "--json", help="Print what was merged as JSON."),
) -> None:
    """Copy every study of SOURCE (batches, reproduce studies, replicate groups) with its runs,
    trials, samples, profile sets and knowledge into this store, in one transaction.

    A study already here with identical content is skipped, so merging again adds nothing; a
    name here with other content is refused (use --prefix). SOURCE is never written.
    """
    if prefix and (len(prefix) > 100 or not prefix.isprintable()):
        fail(f"--prefix: must be 1-100 printable characters, got {prefix!r}")
    with user_errors():
        from delibctl.cli.store_access import open_store
        from delibctl.store.mergesource import open_source
        from delibctl.store.engine import resolve_url

        target = resolve_url((ctx.find_root().obj or {}).get("db"))
        # The source first: a bad one is refused before the target is opened (or created).
        with open_source(resolve_url(source), target) as src, open_store(ctx, write=True) as store:
            report = store.merge_from(src, prefix=prefix)
    if as_json:
        print_json(report.as_dict())
        return
    c = report.counts
    copied = (f"merged {len(report.copied)} studies ({c.get('runs', 0)} runs, {c.get('trials', 0)} trials, "
              f"{c.get('samples', 0)} samples, {c.get('profile_sets', 0)} profile sets)")
    typer.echo(f"{copied} from {report.source} into {report.target}"
               + (f" with prefix {prefix!r}" if prefix else "") + f"; skipped {len(report.skipped)} (already here)")
    for what in report.left_out:
        typer.echo(f"note: not copied (no study refers to it): {what}")


@app.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def downgrade(ctx: typer.Context) -> None:
    """Refused: delibctl never downgrades a store; restore the backup `db upgrade` made instead."""
    fail("downgrades are not supported: restore the backup `delibctl db upgrade` made "
         "(<file>.bak-<revision>-<UTC time>) with an older delibctl")
