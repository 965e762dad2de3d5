"""What a command prints besides tables: JSON, and the progress of its trials."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import typer


def print_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, sort_keys=True, default=_jsonable))


def say_none_listed(what: str, *filters: str | None) -> None:
    """A list command that matched nothing says so in one line on stderr, naming the filters
    given: ``no runs of kind train with status running`` (not with --json, whose ``[]`` says it).
    ``filters``: phrases such as ``"with status running"``, None for a filter not given."""
    given = [f for f in filters if f]
    typer.echo(f"no {what} " + (" ".join(given) if given else "in this store"), err=True)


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

    def __init__(self, total: int, label: str, quiet: bool = False, done: int = 0) -> None:
        """``total`` trials, of which ``done`` are stored already (a resumed batch counts on
        from them; the share intercepted and the time left are of this command's trials)."""
        import time

        self.total, self.label, self.quiet = total, label, quiet
        self.done = self.start = done
        self.success = 0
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
            self._task = self._bar.add_task(self.label, total=self.total, completed=self.start, success="-")
        return self

    def advance(self, intercepted: bool) -> None:
        self.done += 1
        self.success += intercepted
        share = f"{100 * self.success / (self.done - self.start):.0f}%"
        if self._bar is not None:
            self._bar.update(self._task, advance=1, success=share)
            return
        now = self._clock()
        due = self.done % self._every == 0 or self.done == self.total or now - self._said >= self.PLAIN_EVERY_S
        if not self.quiet and due:
            self._said = now
            typer.echo(f"{self.label}: {self.done}/{self.total} trials, intercepted {share}, "
                       f"{progress_times(now - self._started, self.done - self.start, self.total - self.start)}", err=True)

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
