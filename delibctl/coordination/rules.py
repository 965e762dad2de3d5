"""The selection rules of section III over one problem class's arms (process, budget).

Q is an expected error, so "best quality" is the least Q. Ties go to the cheaper budget, then
to the process order given by the caller (binary, qualitative, quantitative).

:data:`RULES` names the rules the coordinator applies (``SelectionRule.name``), each a function
of the class's table and the rule's parameters (:class:`SelectionRule`); :data:`RULE_NAMES` is
its keys, the one list of them. A new rule is one function and one entry there.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from delibctl.config import LearningConfig
from delibctl.coordination.profiles import Arm


@dataclass(frozen=True, slots=True)
class SelectionRule:
    """Which section III rule the coordinator applies, with its parameter."""

    name: str = "tolerance"
    tolerance: float = LearningConfig().tolerance  # for "tolerance": the config's default (one home)
    deadline_ms: float = float("inf")  # for "deadline"
    quality: float = 0.0  # m of expected error, for "quality"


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


def tolerance_rule(table: Table, rule: SelectionRule) -> Arm:
    """"tolerance" (experiment 2): the cheapest arm within ``rule.tolerance`` of the best."""
    return cheapest_near_best(table, rule.tolerance)


def best_rule(table: Table, rule: SelectionRule) -> Arm:
    """"best": the least Q whatever it costs."""
    return best_quality(table)


def deadline_rule(table: Table, rule: SelectionRule) -> Arm:
    """"deadline": the best arm ready by ``rule.deadline_ms``; when nothing known is ready in
    time, the cheapest arm known."""
    arm = best_by_deadline(table, rule.deadline_ms)
    return arm if arm is not None else min(table, key=lambda a: (a[1], table[a]))


def quality_rule(table: Table, rule: SelectionRule) -> Arm:
    """"quality": the fastest arm whose Q is at most ``rule.quality``; when no arm reaches it,
    the best there is."""
    arm = fastest_reaching(table, rule.quality)
    return arm if arm is not None else best_quality(table)


# The coordinator's rules by name, in the order the CLI lists them (the first is the default).
RULES: dict[str, Callable[[Table, SelectionRule], Arm]] = {
    "tolerance": tolerance_rule,
    "best": best_rule,
    "deadline": deadline_rule,
    "quality": quality_rule,
}

RULE_NAMES: tuple[str, ...] = tuple(RULES)
