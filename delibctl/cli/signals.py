"""SIGINT and SIGTERM: each ends a command in one line and exit code 128 + N, after its cleanup."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any, NoReturn

import typer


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
