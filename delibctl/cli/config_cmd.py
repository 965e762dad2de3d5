"""``delibctl config``: the settings a study runs with, as TOML to keep, edit and pass back."""

from __future__ import annotations

from pathlib import Path

import typer

from delibctl.cli.config_access import load_config
from delibctl.cli.errors import fail, user_errors

app = typer.Typer(
    help="The study's settings as TOML: `delibctl config show > mine.toml`, edit, then `--config mine.toml`.",
    no_args_is_help=True,
)


_CONFIG = typer.Option(None, "--config", help="A config file: print it with every setting it leaves out at its default.")


@app.command()
def show(config: Path | None = _CONFIG) -> None:
    """Print the effective config as TOML (without --config: the built-in defaults, the paper's
    study); what it prints reads back, with --config, as exactly that config."""
    from delibctl import config as cfgmod

    with user_errors():
        cfg = load_config(config)
        if config is None:
            header = cfgmod.PAPER_HEADER
        else:  # a comment line: a path's control characters (a newline) would end it
            shown = "".join(ch if ch.isprintable() else "?" for ch in str(config))
            header = f"# {shown}, with every setting it leaves out at its default.\n"
        text = cfgmod.to_toml(cfg, header)
    typer.echo(text, nl=False)


@app.command()
def path() -> None:
    """Print where the installed default config is (the same as `delibctl config show`)."""
    from delibctl import config as cfgmod

    where = cfgmod.shipped_path()
    if not where.is_file():
        fail(f"{where}: the default config is missing from this installation (reinstall delibctl)")
    typer.echo(str(where))
