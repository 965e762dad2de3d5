"""One-line errors: what a user can get wrong becomes one ``error:`` line on stderr and an exit code."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import NoReturn

import typer

from delibctl.cli.signals import stopped

EXIT_USAGE = 2  # bad input: the same code typer uses for its own parameter errors
EXIT_FAILED = 1  # the command ran and found a problem (e.g. db check)


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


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
