"""``delibctl ui``: the store in a browser, read-only (delibctl/ui/, docs/ui.md)."""

from __future__ import annotations

import typer

from delibctl.cli.errors import fail, user_errors

DEFAULT_PORT = 8765
EXTRA = "pip install 'delibctl[ui]'"


def ui(
    ctx: typer.Context,
    host: str = typer.Option("127.0.0.1", "--host", metavar="ADDRESS", help="Address to listen on; anything but loopback needs a token (one is made if --token is not given)."),
    port: int = typer.Option(DEFAULT_PORT, "--port", min=0, max=65535, help="Port to listen on; 0: a free one (the URL printed says which)."),
    refresh: float = typer.Option(2.0, "--refresh", min=0.1, max=3600, metavar="SECONDS", help="Seconds between a page's progress updates."),
    token: str | None = typer.Option(None, "--token", envvar="DELIBCTL_UI_TOKEN", metavar="TOKEN", help="The token every request must carry (default: none on loopback, a new random one elsewhere)."),
) -> None:
    """Browse the store in a web page, read-only: studies, batches and their runs as they progress,
    the report's tables and figures, comparisons, profile sets. Ctrl-C stops it."""
    try:
        import jinja2  # noqa: F401
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        fail(f"delibctl ui needs its web stack ({exc.name} is not installed): {EXTRA}")
    from delibctl.cli.signals import Interrupted, stopped
    from delibctl.ui.security import is_loopback, new_token
    from delibctl.ui.serve import bind, serve

    if token is not None and not token.strip():
        fail("--token: must not be empty")
    if token is None and not is_loopback(host):
        token = new_token()
    with user_errors():
        from delibctl.cli.store_access import stale_after_s
        from delibctl.store import open_store, resolve_url
        from delibctl.store.engine import sqlite_path, where_of

        url = resolve_url((ctx.find_root().obj or {}).get("db"))
        max_age = stale_after_s()
        store = open_store(url, create=False, read_only=True)
        store.stale_after_s = max_age
        try:
            bound = bind(host, port)
        except OSError as exc:
            raise ValueError(f"--host/--port: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        where = where_of(url, sqlite_path(url))
        typer.echo(f"delibctl ui: {where}, read-only, at {bound.url(token)}", color=False)
        typer.echo("(Ctrl-C stops it)", err=True)
        with store:
            signum = serve(store, bound, token, where, refresh)
    if signum is not None:
        stopped(Interrupted(signum), "delibctl ui stopped")


def register(app: typer.Typer) -> None:
    app.command()(ui)
