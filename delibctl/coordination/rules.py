"""The selection rules of section III over one problem class's arms (process, budget).

Q is an expected error, so "best quality" is the least Q. Ties go to the cheaper budget, then
to the process order given by the caller (binary, qualitative, quantitative).
"""

from __future__ import annotations

from collections.abc import Mapping

from delibctl.coordination.profiles import Arm

Table = Mapping[Arm, float]  # arm -> Q (expected error, m)


def _order(arm: Arm) -> tuple[float, str]:
    return (arm[1], arm[0])


def best_quality(table: Table) -> Arm:
    """argmax_d Q(C, d, inf): the best estimated prediction whatever it costs."""
    return min(table, key=lambda a: (table[a], *_order(a)))


def best_by_deadline(table: Table, deadline_ms: float) -> Arm | None:
    """argmax_{d, t' <= t} Q(C, d, t'): the best prediction ready by the deadline."""
    ready = {a: q for a, q in table.items() if a[1] <= deadline_ms + 1e-9}
    return best_quality(ready) if ready else None


def fastest_reaching(table: Table, quality: float) -> Arm | None:
    """The least t (and its d) whose estimated error is at most ``quality`` metres."""
    good = [a for a, q in table.items() if q <= quality]
    return min(good, key=lambda a: (a[1], table[a], a[0])) if good else None


def cheapest_near_best(table: Table, tolerance: float) -> Arm:
    """Experiment 2's "highest quality prediction in the least amount of time": the cheapest
    arm whose Q is within ``tolerance`` metres of the class's best."""
    best = min(table.values())
    return min((a for a, q in table.items() if q <= best + tolerance + 1e-12), key=lambda a: (a[1], table[a], a[0]))
