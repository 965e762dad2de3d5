"""Numbers typed by a user (an option, a parameter, an environment variable): one reading,
each caller saying in its own words what was wrong."""

from __future__ import annotations

import math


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
