"""What a user types (an option, a parameter, an environment variable, a config key): numbers
read one way, each caller saying in its own words what was wrong, and names checked against the
ones there are, with a suggestion for a near miss."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable


def nonnegative_number(text: str, *, not_a_number: str, out_of_range: str,
                       error: type[Exception] = ValueError) -> float:
    """``text`` as a finite number >= 0. ``error(not_a_number)`` if it is not a number at all,
    ``error(out_of_range)`` if it is NaN, infinite or negative."""
    try:
        value = float(text)
    except ValueError:
        raise error(not_a_number) from None
    if not math.isfinite(value) or value < 0:
        raise error(out_of_range)
    return value


def closest(name: str, choices: Iterable[str]) -> str | None:
    """The one of ``choices`` closest to the mistyped ``name`` (difflib's ratio of at least 0.6),
    None when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'alpha'?)`` when one of ``choices`` is close to ``name``, else ``""``:
    a suffix for an error."""
    near = closest(name, choices)
    return f" (did you mean {near!r}?)" if near else ""


def unknown(kind: str, name: str, choices: Iterable[str]) -> str:
    """The one message for a name that is not among ``choices``: ``unknown selector 'coordinted'
    (did you mean 'coordinated'? choose from ...)``."""
    listed = list(choices)
    hint = did_you_mean(name, listed)
    return f"unknown {kind} {name!r} ({hint[2:-1] + ' ' if hint else ''}choose from {', '.join(listed)})"
