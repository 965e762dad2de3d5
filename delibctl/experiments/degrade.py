"""Wrong or incomplete profiles (the paper's future work): degraded copies of a ProfileTable.

Two degradations, each a pure function of a table, a level and a generator:

* ``with_noise``: Gaussian noise of standard deviation ``sd`` metres added to every Q, the
  result clipped at 0, because Q is an expected prediction error and an error is never
  negative (the store refuses a negative Q, too). Counts are kept: the coordinator still
  trusts an entry as much as before, only its value is wrong.
* ``with_missing``: a fraction of the class entries removed, chosen uniformly without
  replacement. Only class entries exist in a table; the pooled fallback is computed from the
  entries that remain (ProfileTable.pooled), so removal starves it too, and an arm removed
  from every class is unknown: the default arm decides when nothing is known.

Entries are visited in the table's sorted order, so the same generator state gives the same
degraded table whatever order the store returned the rows in.
"""

from __future__ import annotations

import math

import numpy as np

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.parsing import unknown


def removed_count(fraction: float, entries: int) -> int:
    """How many of ``entries`` a removal of ``fraction`` takes: fraction x entries rounded half
    up (Python's round() rounds half to even, which would make 0.5 of 3 and of 5 both 2)."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"a fraction to remove is in [0, 1], got {fraction}")
    return min(entries, int(math.floor(fraction * entries + 0.5)))


def with_noise(table: ProfileTable, sd: float, rng: np.random.Generator) -> ProfileTable:
    """Every Q plus N(0, sd^2), clipped at 0; ``sd`` 0 returns an equal copy (nothing drawn)."""
    if not math.isfinite(sd) or sd < 0:
        raise ValueError(f"a noise level is a finite standard deviation >= 0, got {sd}")
    entries = list(table)
    if sd == 0 or not entries:
        return table.copy()
    noise = rng.normal(0.0, sd, size=len(entries))
    return ProfileTable({key: ProcessProfile(max(0.0, p.q + float(z)), p.count)
                         for (key, p), z in zip(entries, noise)})


def with_missing(table: ProfileTable, fraction: float, rng: np.random.Generator) -> ProfileTable:
    """The table without ``removed_count(fraction, len(table))`` entries drawn at random."""
    entries = list(table)
    k = removed_count(fraction, len(entries))
    if k == 0:
        return table.copy()
    gone = set(int(i) for i in rng.choice(len(entries), size=k, replace=False))
    return ProfileTable({key: p for i, (key, p) in enumerate(entries) if i not in gone})


AXES = ("noise", "missing")  # in this order: the axis index is part of each draw's seed


def degrade(table: ProfileTable, axis: str, level: float, rng: np.random.Generator) -> ProfileTable:
    if axis == "noise":
        return with_noise(table, level, rng)
    if axis == "missing":
        return with_missing(table, level, rng)
    raise ValueError(f"{unknown('degradation', axis, AXES)}")
