"""Transient database loss is survived: a store call that meets a lost connection or a busy
database is redone whole, on fresh connections, with growing waits, for a settable time.

What is transient: :class:`~delibctl.store.errors.StoreLost` (PostgreSQL restarted, failed over,
unreachable for a moment: SQLSTATEs 57P01/57P02/57P03/08000/08003/08006, libpq's "server closed
the connection", "connection refused", "the database system is starting up / shutting down")
and :class:`~delibctl.store.errors.StoreBusy` (SQLite's ``database is locked`` past its busy
timeout; PostgreSQL's lock timeout, deadlock, serialization failure). Anything else (a wrong
password, a missing table, a duplicate) is said at once, as before.

Only a store that has connected once retries: opening a store is never retried, so a wrong
host or port is still one line at once. A call is retried only at its outermost level (a
call made inside another is retried with it), and a store that has given up once (the loss
outlasted ``seconds``) does not retry again, so the error path's own writes fail at once and
the command ends with the first error.

A transaction that failed is redone whole: the server rolled it back. One whose COMMIT got no
answer (``StoreError.commit_unknown``) may have committed: it is redone only if its method is
listed as safe to redo (its second run writes nothing new), or after its resolver has looked
at what is stored and found it missing; a write with neither is not retried past an unknown
commit (docs/store.md, "Transient database loss").
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

from delibctl import testhooks
from delibctl.store.errors import StoreBusy, StoreError, StoreLost

RETRY_S = 60.0  # the command line's default ($DELIBCTL_RETRY_S); a Store opened from Python: 0 (off)
FIRST_WAIT_S = 0.25
MAX_WAIT_S = 5.0
TRANSIENT = (StoreLost, StoreBusy)

# A resolver looks, after an unknown commit, at whether the write is stored: (True, what the
# call returns) if it is, (False, None) if it is not (the write is then redone).
Resolution = tuple[bool, Any]
Resolver = Callable[..., Resolution]


def waits() -> Iterator[float]:
    """The waits between attempts, the same every time: 0.25 s, doubling, capped at 5 s.

    >>> from itertools import islice
    >>> list(islice(waits(), 7))
    [0.25, 0.5, 1.0, 2.0, 4.0, 5.0, 5.0]
    """
    wait = FIRST_WAIT_S
    while True:
        yield wait
        wait = min(wait * 2, MAX_WAIT_S)


@dataclass(slots=True)
class Retry:
    """A store's retry setting and what its calls have met.

    ``reconnected``: a loss was retried since the last stored trials (the one-learner check
    that save_trials then makes, see docs/store.md); ``sleep``: how a wait is spent (a test
    does its outage there, deterministically)."""

    seconds: float = 0.0
    connected: bool = False
    gave_up: bool = False
    reconnected: bool = False
    losses: int = 0
    waited_s: float = 0.0
    inside: bool = False
    sleep: Callable[[float], None] = field(default=time.sleep)


class Retrying(Protocol):
    retry: Retry

    def close(self) -> None: ...


T = TypeVar("T")


def _given_up(exc: StoreError, seconds: float) -> StoreError:
    return type(exc)(f"{exc} (retried for {seconds:g} s: $DELIBCTL_RETRY_S)")


def call_retried(store: Retrying, method: Callable[..., Any], name: str, args: tuple[Any, ...],
                 kwargs: Mapping[str, Any], redo: frozenset[str], resolvers: Mapping[str, Resolver]) -> Any:
    """``method(store, *args, **kwargs)``, redone while it meets a transient loss (see above)."""
    state = store.retry
    schedule = waits()
    deadline: float | None = None  # from the first loss: the attempts' own time counts too
    unknown = False
    losses = 0
    while True:
        try:
            stored, value = resolvers[name](store, *args, **kwargs) if unknown and name in resolvers else (False, None)
            if not stored:
                value = method(store, *args, **kwargs)
            if deadline is not None:
                testhooks.report_retried(name, losses, time.monotonic() - deadline + state.seconds)
            return value
        except TRANSIENT as exc:
            unknown = unknown or exc.commit_unknown
            now = time.monotonic()
            deadline = now + state.seconds if deadline is None else deadline
            if unknown and name not in redo and name not in resolvers:
                raise  # it may be stored, and nothing says how to tell: as without retrying
            if now >= deadline:
                state.gave_up = True
                raise _given_up(exc, state.seconds) from None
            wait = min(next(schedule), deadline - now)
            state.losses += 1
            losses += 1
            state.reconnected = True
            store.close()  # every pooled connection may be dead: the next attempt opens new ones
            state.sleep(wait)
            state.waited_s += wait


def retrying(redo: frozenset[str], resolvers: Mapping[str, Resolver], names: frozenset[str]) -> Callable[[type[T]], type[T]]:
    """Class decorator: each method in ``names`` retried as :func:`call_retried` says."""

    def wrap(name: str, method: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(method)
        def call(self: Any, *args: Any, **kwargs: Any) -> Any:
            state: Retry = self.retry
            if state.inside or state.seconds <= 0 or not state.connected or state.gave_up:
                return method(self, *args, **kwargs)
            state.inside = True
            try:
                return call_retried(self, method, name, args, kwargs, redo, resolvers)
            finally:
                state.inside = False

        return call

    def decorate(cls: type[T]) -> type[T]:
        for name in sorted(names):
            setattr(cls, name, wrap(name, getattr(cls, name)))
        return cls

    return decorate
