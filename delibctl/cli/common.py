"""What every command shares: one-line errors, the config, output paths, progress.

Heavy modules (pymunk, sqlalchemy, matplotlib, scipy) are imported inside the commands that
use them, so ``delibctl --help`` starts fast.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, NoReturn

import typer
import typer.core

if TYPE_CHECKING:
    from delibctl.config import Config

EXIT_USAGE = 2  # bad input: the same code typer uses for its own parameter errors
EXIT_FAILED = 1  # the command ran and found a problem (e.g. db check)


# Help texts name the registered processes and selectors, plugins included. Finding the plugins
# reads every installed package's entry points (importlib.metadata: about a third of what
# `delibctl --help` costs beyond typer), so an option's help holds one of these markers and the
# root group writes the names in only for the command being run or asked for help
# (OneLineErrors.resolve_command); `delibctl --help` and `--version` never look for plugins.
PROCESS_CHOICES = "{registry_processes}"
SELECTOR_CHOICES = "{registry_selectors}"


def _registry_names() -> dict[str, Callable[[], tuple[str, ...]]]:
    from delibctl.registry import process_names, selector_names

    return {PROCESS_CHOICES: process_names, SELECTOR_CHOICES: selector_names}


def expand_choices(command: Any) -> None:
    """Write the registry's names into the help of ``command``'s options (and its subcommands')."""
    from delibctl.registry import choices_help

    names = _registry_names()
    stack = [command]
    while stack:
        cmd = stack.pop()
        stack.extend(getattr(cmd, "commands", {}).values())
        for param in cmd.params:
            text = getattr(param, "help", None)
            if text and "{registry_" in text:
                for marker, listed in names.items():
                    if marker in text:
                        text = text.replace(marker, choices_help(listed))
                param.help = text


def settle_imports(*modules: str) -> None:
    """Import a command's heavy modules now and exempt what they built from garbage collection.

    matplotlib, scipy and SQLAlchemy leave several hundred thousand long-lived objects; the
    first full collection afterwards (triggered by whatever allocates next, e.g. reading
    10,000 rows) would walk all of them, which cost ``report`` 0.1-0.2 s per run.
    ``gc.freeze`` moves them to the permanent generation; nothing of ours is among them.
    """
    import gc
    import importlib

    for name in modules:
        importlib.import_module(name)
    gc.freeze()


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread wherever it is (see :func:`stop_signals`).

    A KeyboardInterrupt, so that what a Ctrl-C does on its way out (run_batch commits the
    finished trials and marks its run interrupted, an executor stops its workers) happens for
    SIGTERM too.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _Stop:
    """What :func:`stop_signals` knows: the first signal, and whether :func:`stopped` said it."""

    signum: int | None = None
    said = True  # outside stop_signals: nothing to raise


_STOP = _Stop()
# Once a signal has come, SIGALRM every RAISE_AGAIN_S raises it again until it is said: an
# exception raised while a weakref callback or a __del__ runs (the garbage collector runs them
# anywhere) is dropped by Python, which would leave the command running.
RAISE_AGAIN_S = 0.1


def _on_signal(signum: int, _frame: FrameType | None) -> None:
    if _STOP.said:
        return
    if _STOP.signum is None:
        _STOP.signum = signum
        if hasattr(signal, "setitimer"):
            signal.signal(signal.SIGALRM, _on_signal)
            signal.setitimer(signal.ITIMER_REAL, RAISE_AGAIN_S, RAISE_AGAIN_S)
    elif _handling_interrupt():
        return  # it is being handled: let its cleanup (a commit, a status, the workers) run
    raise Interrupted(_STOP.signum)


def _handling_interrupt() -> bool:
    """Whether a KeyboardInterrupt is being handled: the one in hand, or one it was raised
    while handling (a KeyError inside a cleanup's SQLAlchemy, say)."""
    exc = sys.exc_info()[1]
    for _ in range(100):  # a context chain is short; never follow a cycle for ever
        if exc is None:
            return False
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__context__
    return True


def _quiet_unraisable(hook: Callable[[Any], None]) -> Callable[[Any], None]:
    def unraisable(info: Any) -> None:
        if not isinstance(info.exc_value, Interrupted):  # ours is raised again (RAISE_AGAIN_S)
            hook(info)

    return unraisable


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """For the block, SIGINT and SIGTERM raise :class:`Interrupted`, until :func:`stopped` has
    said it.

    A signal while one is being handled (a second Ctrl-C) is ignored, so the cleanup the first
    starts (a commit, a run's status, stopping the workers: moments) runs to its end and the
    command still says one line. Once a signal has come the handlers stay, for the process is
    on its way out; otherwise the previous ones are restored. A signal ignored when the block
    starts stays ignored (a shell starts a script's background jobs with SIGINT ignored, so
    that a Ctrl-C meant for the foreground passes them by). Outside the main thread, a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STOP.signum, _STOP.said = None, False
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet_unraisable(hook)
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        _STOP.said = True
        if _STOP.signum is None:
            for s, h in previous.items():
                signal.signal(s, signal.SIG_DFL if h is None else h)
            sys.unraisablehook = hook
        elif hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)


def stopped(exc: KeyboardInterrupt, line: str = "interrupted") -> NoReturn:
    """The one place a signal becomes its line on stderr and exit code 128 + N (130 for
    SIGINT, 143 for SIGTERM, as a shell reports a process the signal ended)."""
    _STOP.said = True
    if hasattr(signal, "setitimer"):
        signal.setitimer(signal.ITIMER_REAL, 0)
    typer.echo(line, err=True)
    raise typer.Exit(128 + getattr(exc, "signum", signal.SIGINT)) from None


class OnInterrupt:
    """What a command says when a signal stops it, yielded by :func:`user_errors`.

    ``say``, set once the command knows what it writes, returns the line: what is saved and
    the command that resumes it. It is called after the cleanup; if it fails (a store that
    cannot be read now), the line is plain ``interrupted``.
    """

    def __init__(self) -> None:
        self.say: Callable[[], str] | None = None

    def line(self) -> str:
        try:
            return self.say() if self.say is not None else "interrupted"
        except Exception:  # noqa: BLE001  (whatever it was, the line must still be said)
            return "interrupted"


@contextlib.contextmanager
def user_errors() -> Iterator[OnInterrupt]:
    """Turn the errors a user can cause into one line on stderr and exit code 2, and a signal
    into the line the command set on the :class:`OnInterrupt` yielded (see :func:`stopped`)."""
    from delibctl.config import ConfigError

    try:
        from delibctl.store.errors import StoreError
    except ImportError:  # pragma: no cover
        StoreError = ConfigError  # type: ignore[misc,assignment]
    import sqlite3

    from sqlalchemy.exc import SQLAlchemyError

    on_interrupt = OnInterrupt()
    try:
        yield on_interrupt
    except (ConfigError, StoreError, ValueError) as exc:
        fail(str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__)
    except (SQLAlchemyError, sqlite3.Error) as exc:  # the store translates these; a safety net
        text = str(getattr(exc, "orig", None) or exc).splitlines()
        fail(f"database error ({text[0] if text else exc.__class__.__name__})")
    except OSError as exc:  # a file the command reads or writes
        where = f"{exc.filename}: " if exc.filename else ""
        fail(f"{where}{exc.strerror or exc.__class__.__name__}")
    except KeyboardInterrupt as exc:
        stopped(exc, on_interrupt.line())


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

    def main(self, *args: Any, standalone_mode: bool = True, **kwargs: Any) -> Any:
        cx = click_module("exceptions")

        if not standalone_mode:
            return super().main(*args, standalone_mode=False, **kwargs)
        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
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


class PlainArgument(typer.core.TyperArgument):
    """An argument shown as ``NAME`` in usage and help, not typer's ``{name}`` and ``<str>``."""

    def display_type(self, ctx: Any) -> str:
        return ""

    def _usage_display_name(self) -> str:
        name = self.display_name_raw if self.required else f"[{self.display_name_raw}]"
        return name + ("..." if self.nargs != 1 else "")


# What help shows after an option: the word a user types there (`--trials N`), not typer's
# `<int>`. By option name first, then by the option's type; an explicit metavar= wins.
METAVARS = {
    "--name": "NAME", "--profiles": "NAME", "--study": "NAME", "--resume": "NAME",
    "--process": "PROCESS", "--selector": "SELECTOR", "--rule": "RULE", "--format": "FORMAT",
    "--variant": "KEY", "--param": "SECTION.KEY=V1,V2", "--feature": "FEATURE=VALUE", "--class": "CLASS",
    "--budget": "MS", "--deadline-ms": "MS", "--quality": "METRES", "--tolerance": "METRES", "--alpha": "RATE",
    "--kind": "KIND", "--status": "STATUS", "--limit": "N",
}
TYPE_METAVARS = {"int": "N", "float": "X", "Path": "PATH", "str": "TEXT"}
JSON_HELP = "Print machine-readable JSON instead of tables."


def name_metavar(param: Any) -> None:
    """Give an option without its own metavar the one METAVARS (or its type) says, an argument
    its name in capitals, a --json flag without help the common one."""
    kind = getattr(param, "param_type_name", "")
    if kind == "argument":
        if param.metavar is None:
            param.metavar = param.name.upper()
        if isinstance(param, typer.core.TyperArgument):
            param.__class__ = PlainArgument
        return
    if kind != "option":
        return
    if "--json" in param.opts and not param.help:
        param.help = JSON_HELP
    if param.metavar is not None or getattr(param, "is_flag", False):
        return
    named = next((METAVARS[o] for o in param.opts if o in METAVARS), None)
    if named is None:
        annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
        text = getattr(annotation, "__name__", None) or str(annotation)
        named = next((v for k, v in TYPE_METAVARS.items() if k in text), None)
    if named is not None:
        param.metavar = named


def load_config(path: Path | None, **overrides: dict[str, Any]) -> "Config":
    """The config file (or the built-in paper defaults) with command-line overrides applied."""
    from delibctl import config as cfgmod

    cfg = cfgmod.load(path) if path is not None else cfgmod.DEFAULT
    data = cfg.to_dict()
    changed = False
    for section, values in overrides.items():
        for key, value in values.items():
            if value is not None:
                data[section][key] = value
                changed = True
    return cfgmod.from_mapping(data) if changed else cfg


def given(ctx: typer.Context, param: str) -> bool:
    """Whether the user set ``param`` (on the command line or through its environment variable)."""
    source = ctx.get_parameter_source(param)
    core = click_module("core")
    return source in (core.ParameterSource.COMMANDLINE, core.ParameterSource.ENVIRONMENT)


def option_name(param: str) -> str:
    return "--" + param.replace("_", "-")


def refuse_changed(ctx: typer.Context, what: str, stored: dict[str, Any], values: dict[str, Any]) -> None:
    """``--resume``: an option the user gave that differs from what ``what`` was started with
    is refused, naming the stored value (rather than silently resuming the stored plan)."""
    for param, was in stored.items():
        if given(ctx, param) and values[param] != was:
            fail(f"{option_name(param)}: {what} was started with {_shown(was)}, not {_shown(values[param])} "
                 "(leave the option out to resume it as it was)")


def refuse_given(ctx: typer.Context, params: dict[str, str]) -> None:
    """Options that do not apply (param -> why not) are refused, not silently ignored."""
    for param, why in params.items():
        if given(ctx, param):
            fail(f"{option_name(param)}: {why}")


# --executor and --scheduler, on every command that takes --workers.
EXECUTOR_HELP = ("Where the trials run: local (this machine's processes) or dask (a dask.distributed cluster: "
                 "a LocalCluster of --workers processes, or the one at --scheduler). Results are identical.")
SCHEDULER_ENV = "DELIBCTL_SCHEDULER"
SCHEDULER_HELP = ("With --executor dask: join the running dask scheduler at this address (tcp://HOST:PORT) "
                  "instead of starting a LocalCluster.")


def executor_option() -> Any:
    return typer.Option("local", "--executor", metavar="EXECUTOR", help=EXECUTOR_HELP)


def scheduler_option() -> Any:
    return typer.Option(None, "--scheduler", envvar=SCHEDULER_ENV, metavar="ADDRESS", help=SCHEDULER_HELP)


def check_executor(ctx: typer.Context, executor: str, scheduler: str | None) -> str | None:
    """Refuse a bad --executor or --scheduler before any work; the scheduler address to use.

    --scheduler on the command line without --executor dask is refused; $DELIBCTL_SCHEDULER is
    only read by an executor that takes a scheduler (dask: a shell that exports it can still run a
    command locally). The executor must be able to run here (dask installed): otherwise one line
    saying how to get it.
    """
    from delibctl.experiments.executor import executor_class, scheduler_executors

    try:
        cls = executor_class(executor)  # what the executor can do is said by its class, not its name
    except ValueError as exc:
        fail(str(exc))
    from_line = ctx.get_parameter_source("scheduler") == click_module("core").ParameterSource.COMMANDLINE
    if not cls.takes_scheduler:
        if from_line:
            fail(f"--scheduler: only with --executor {scheduler_executors()}")
        return None
    if scheduler is not None:
        if not scheduler.strip():
            fail("--scheduler: an empty address (tcp://HOST:PORT)")
        refuse_given(ctx, {"workers": "not with --scheduler (the cluster's workers run the trials)"})
    try:
        cls.check_available()
    except ValueError as exc:
        fail(str(exc))
    return scheduler


def _shown(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    return repr(value) if isinstance(value, str) else str(value)


def config_difference(a: "Config", b: "Config") -> str | None:
    """The first setting (``section.key: a vs b``) in which two configs differ; None if equal."""
    da, db = a.to_dict(), b.to_dict()
    for section in sorted(set(da) | set(db)):
        sa, sb = da.get(section, {}), db.get(section, {})
        for key in sorted(set(sa) | set(sb)):
            if sa.get(key) != sb.get(key):
                return f"{section}.{key}: {sa.get(key)!r} vs {sb.get(key)!r}"
    return None


def check_output_path(path: Path | None, suffixes: tuple[str, ...] | None = None) -> None:
    """Fail before any work if ``path`` cannot be written."""
    if path is None:
        return
    if path.is_dir():
        fail(f"{path}: is a directory")
    if suffixes and path.suffix.lower() not in suffixes:
        fail(f"{path}: must end in {' or '.join(suffixes)}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        fail(f"{path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        fail(f"{path}: not writable")
    # Permissions are not the whole story (root may write anywhere, yet not under /proc): try.
    existed = path.exists()
    try:
        with path.open("a"):
            pass
    except OSError as exc:
        fail(f"{path}: not writable ({exc.strerror or exc.__class__.__name__})")
    if not existed:
        path.unlink(missing_ok=True)


def check_number(name: str, value: float | None, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False) -> None:
    if value is None:
        return
    if not math.isfinite(value):
        fail(f"{name}: must be a finite number, got {value}")
    if low is not None and (value < low or (low_open and value == low)):
        fail(f"{name}: must be {'>' if low_open else '>='} {low:g}, got {value:g}")
    if high is not None and value > high:
        fail(f"{name}: must be <= {high:g}, got {value:g}")


def print_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, sort_keys=True, default=_jsonable))


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class Progress:
    """A rich progress bar on a terminal; otherwise (a pipe, a log, a batch job) a plain line
    now and then with the elapsed time and an estimate of what is left; nothing with ``--json``."""

    # A plain line at least every this many seconds, and at every tenth of the work.
    PLAIN_EVERY_S = 30.0

    def __init__(self, total: int, label: str, quiet: bool = False) -> None:
        import time

        self.total, self.label, self.quiet = total, label, quiet
        self.done = self.success = 0
        self._bar: Any = None
        self._task: Any = None
        self._tty = sys.stderr.isatty() and not quiet
        self._every = max(1, total // 10)
        self._clock = time.monotonic
        self._started = self._said = self._clock()

    def __enter__(self) -> "Progress":
        if self._tty:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("intercepted {task.fields[success]}"), TimeElapsedColumn(), TextColumn("eta"),
                TimeRemainingColumn(), transient=False,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(self.label, total=self.total, success="-")
        return self

    def advance(self, intercepted: bool) -> None:
        self.done += 1
        self.success += intercepted
        share = f"{100 * self.success / self.done:.0f}%"
        if self._bar is not None:
            self._bar.update(self._task, advance=1, success=share)
            return
        now = self._clock()
        due = self.done % self._every == 0 or self.done == self.total or now - self._said >= self.PLAIN_EVERY_S
        if not self.quiet and due:
            self._said = now
            typer.echo(f"{self.label}: {self.done}/{self.total} trials, intercepted {share}, "
                       f"{progress_times(now - self._started, self.done, self.total)}", err=True)

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)


def clock_text(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


def progress_times(elapsed: float, done: int, total: int) -> str:
    """``elapsed 1:05, eta 3:10``: the time left at the pace so far (none before the first)."""
    if done >= total:
        return f"elapsed {clock_text(elapsed)}, done"
    eta = clock_text(elapsed * (total - done) / done) if done else "?"
    return f"elapsed {clock_text(elapsed)}, eta {eta}"
