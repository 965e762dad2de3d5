"""The root command group: typer's own usage errors in one line, shared options, signals."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import typer
import typer.core

from delibctl.cli.helptext import expand_choices, name_metavar
from delibctl.cli.signals import stop_signals, stopped


def click_module(name: str) -> Any:
    """``click.<name>`` as typer uses it (typer >= 0.20 carries its own copy of click)."""
    import importlib

    try:
        return importlib.import_module(f"typer._click.{name}")
    except ImportError:  # pragma: no cover
        return importlib.import_module(f"click.{name}")


class OneLineErrors(typer.core.TyperGroup):
    """The root command group: typer's own usage errors (a wrong type, an unknown option or
    command) become one ``error:`` line on stderr with exit code 2, like every other bad input,
    instead of a boxed panel. The root's options listed in ``shared_parameters`` (factories of
    click parameters) are also accepted after any subcommand: ``delibctl runs list --db x.db``."""

    shared_parameters: tuple[Any, ...] = ()

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        shared = [make() for make in self.shared_parameters]
        stack = list(self.commands.values())
        while stack:
            command = stack.pop()
            stack.extend(getattr(command, "commands", {}).values())
            names = {n for p in command.params for n in getattr(p, "opts", ())}
            command.params.extend(p for p in shared if not names & set(p.opts))
            for param in command.params:
                name_metavar(param)


    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        name, command, rest = super().resolve_command(ctx, args)
        if command is not None:
            expand_choices(command)
        return name, command, rest

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        """TyperGroup.main's parameters, in its order (so no positional argument can also be
        ``standalone_mode``); always run with ``standalone_mode=False``, its errors said here."""
        cx = click_module("exceptions")
        extra["windows_expand_args"] = windows_expand_args

        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except cx.NoArgsIsHelpError as exc:
            exc.show()  # no arguments: the help text, as usual
            sys.exit(exc.exit_code)
        except cx.ClickException as exc:
            hint = f" (see `{exc.ctx.command_path} --help`)" if getattr(exc, "ctx", None) is not None else ""
            lines = exc.format_message().splitlines()
            typer.echo(f"error: {lines[0] if lines else exc.__class__.__name__}{hint}", err=True)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)

    def invoke(self, ctx: Any) -> Any:
        """The command, parsed and run, with SIGINT and SIGTERM each ending it in one line."""
        with stop_signals():
            try:
                return super().invoke(ctx)
            except KeyboardInterrupt as exc:  # a signal outside any command's user_errors
                stopped(exc)
