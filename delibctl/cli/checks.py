"""Checks of a command's options before any work: each refusal is one line (see :func:`fail`)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Optional

import typer

from delibctl.cli.errors import fail
from delibctl.cli.group import click_module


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


# The profile set `train` learns into, and `evaluate` and `simulate` read, when given no --profiles.
DEFAULT_PROFILES = "default"
DEFAULT_PROFILES_IS = "the set `delibctl train` learns into without --profiles"  # how messages name it


def note_default_profiles(ctx: typer.Context) -> None:
    """A command that reads DEFAULT_PROFILES because --profiles was left out says so, on stderr
    (the same for `evaluate` and `simulate`: neither picks a set silently)."""
    if not given(ctx, "profiles"):
        typer.echo(f"using profile set {DEFAULT_PROFILES!r} ({DEFAULT_PROFILES_IS}); pass --profiles NAME to "
                   "choose another", err=True)


# --executor and --scheduler, on every command that takes --workers.
EXECUTOR_HELP = ("Where {work}: local (this machine's processes) or dask (a dask.distributed cluster: "
                 "a LocalCluster of --workers processes, or the one at --scheduler). {same} identical.")
SCHEDULER_ENV = "DELIBCTL_SCHEDULER"
SCHEDULER_HELP = ("With --executor dask: join the running dask scheduler at this address (tcp://HOST:PORT) "
                  "instead of starting a LocalCluster.")


def executor_option(work: str = "the trials run", same: str = "Results are") -> Any:
    """--executor, its help saying what it runs (``report``: where a study's figures are drawn)."""
    return typer.Option("local", "--executor", metavar="EXECUTOR",
                        help=EXECUTOR_HELP.format(work=work, same=same))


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


def check_name(option: str, name: Optional[str]) -> None:
    """Names are free text (quotes, spaces, unicode, SQL are fine: they are bound, never spliced
    into SQL) but one line of visible text: control characters and line breaks are refused."""
    import unicodedata

    if name is None:
        return
    if (not name.strip() or len(name) > 200
            or any(unicodedata.category(ch) in ("Cc", "Zl", "Zp") for ch in name)):
        fail(f"{option}: must be 1-200 printable characters, got {name!r}")


def check_workers(workers: Optional[int]) -> None:
    check_counts(("--workers", workers), high=256)


def check_counts(*options: tuple[str, Optional[int]], high: int = 1_000_000) -> None:
    """Each count given (option, value; None: not given) must be in 1..high; the first that is not is said."""
    for option, value in options:
        if value is not None and not 1 <= value <= high:
            fail(f"{option}: must be in 1..{high}, got {value}")


def check_seed(seed: Optional[int]) -> None:
    if seed is not None and seed < 0:
        fail(f"--seed: must be >= 0, got {seed}")


def check_resumable(store: Any, name: str, what: str, stored: object | None, resume: bool) -> None:
    """The one rule of a named plan a command starts or, with --resume, finishes (a sweep, a
    seeds study): the name is its, new unless resumed, and stored when resumed."""
    if stored is None and store.find_study(name) is not None:
        raise ValueError(f"{name!r} is stored already and is not a {what}: choose another name")
    if stored is not None and not resume:
        raise ValueError(f"{what} {name!r} exists: pass --resume to finish it, or choose another name")
    if resume and stored is None:
        raise ValueError(f"no {what} named {name!r} to resume")

