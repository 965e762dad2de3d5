"""Process profiles Q(C, d, t) and the paper's recency-weighted learning rule (section III).

Q holds the *expected error in metres* of process d on problem class C given t ms, on the
evaluation measure (by default how far the goalie, doing what the arm made it do, misses the
ball; the prediction's own error under the horizon and cycle measures): lower is better,
everywhere it is shown. The first sample of an arm sets Q to that error (an
unbiased start); later ones move it by Q <- Q + alpha (e - Q).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

Arm = tuple[str, float]  # (process, budget_ms)


def offered_budget(name: str, budget_ms: float, budgets: Sequence[float]) -> float:
    """The one check of a budget: the offered budget (ms) within 1e-6 ms of ``budget_ms``,
    else ValueError naming them. Every place a budget is given asks this: the CLI (through
    DeliberativeProcess.budget_for), a fixed selector (the arms in use) and a built process's
    links_for (its budgets, which its knowledge, not only the config, decides)."""
    for b in budgets:
        if abs(b - budget_ms) < 1e-6:
            return b
    raise ValueError(f"{name} has no {budget_ms:g} ms budget (its budgets: {', '.join(f'{b:g}' for b in budgets)} ms)")
Key = tuple[int, str, float]  # (problem class index, process, budget_ms)


@dataclass(frozen=True, slots=True)
class ProcessProfile:
    q: float  # expected prediction error (m)
    count: int

    def updated(self, error: float, alpha: float) -> "ProcessProfile":
        if not math.isfinite(error) or error < 0:
            raise ValueError(f"a prediction error must be a finite non-negative number, got {error}")
        if self.count == 0:
            return ProcessProfile(error, 1)
        return ProcessProfile(self.q + alpha * (error - self.q), self.count + 1)


EMPTY = ProcessProfile(math.nan, 0)


class ProfileTable:
    """All profiles of one profile set: Q and sample count per (class, process, budget)."""

    __slots__ = ("_entries", "_pooled")

    def __init__(self, entries: dict[Key, ProcessProfile] | None = None) -> None:
        self._entries: dict[Key, ProcessProfile] = dict(entries or {})
        self._pooled: dict[Arm, ProcessProfile] | None = None

    def __len__(self) -> int:
        return len(self._entries)

    def __iter__(self) -> Iterator[tuple[Key, ProcessProfile]]:
        return iter(sorted(self._entries.items()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ProfileTable) and self._entries == other._entries

    def get(self, key: Key) -> ProcessProfile:
        return self._entries.get(key, EMPTY)

    def copy(self) -> "ProfileTable":
        return ProfileTable(self._entries)

    def learn(self, problem_class: int, process: str, budget_ms: float, error: float, alpha: float) -> ProcessProfile:
        key = (problem_class, process, budget_ms)
        entry = self._entries.get(key, EMPTY).updated(error, alpha)
        self._entries[key] = entry
        self._pooled = None
        return entry

    def learn_all(self, samples: Iterable[tuple[int, str, float, float]], alpha: float) -> None:
        for c, d, t, e in samples:
            self.learn(c, d, t, e, alpha)

    def pooled(self, arm: Arm) -> ProcessProfile:
        """The arm's count-weighted mean Q over every class that has seen it (fallback)."""
        if self._pooled is None:
            sums: dict[Arm, tuple[float, int]] = {}
            for (_, d, t), p in self._entries.items():
                s, n = sums.get((d, t), (0.0, 0))
                sums[(d, t)] = (s + p.q * p.count, n + p.count)
            self._pooled = {a: ProcessProfile(s / n, n) for a, (s, n) in sums.items() if n}
        return self._pooled.get(arm, EMPTY)

    def entries(self) -> dict[Key, ProcessProfile]:
        return dict(self._entries)
