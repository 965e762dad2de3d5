"""``greedy``: a selector that learns as it plays, written outside delibctl.

Per problem class it keeps the running mean of each arm's scored error (what ``observe`` is
told, once the evaluation window has passed) and picks the arm with the least; each arm not yet
tried in a class is tried once first, and with probability ``EPSILON`` it explores at random. It learns only from its own choices (a
bandit), unlike the coordinator, which is trained on every budget of every process first.
"""

from __future__ import annotations

import numpy as np

from delibctl.coordination.selectors import Choice, Feedback, Selector, SelectorContext

EPSILON = 0.1


class GreedySelector(Selector):
    name = "greedy"
    learns_online = True  # its choices depend on earlier trials: a run's trials run in order

    @classmethod
    def build(cls, context: SelectorContext) -> "GreedySelector":
        return cls(context.arms)

    def __init__(self, arms: tuple[tuple[str, float], ...]) -> None:
        self.arms = arms
        self.stats: dict[tuple[int, tuple[str, float]], tuple[int, float]] = {}
        self.tried: set[tuple[int, tuple[str, float]]] = set()  # chosen, scored or not yet

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        untried = [a for a in self.arms if (problem_class, a) not in self.tried]
        if untried:
            self.tried.add((problem_class, untried[0]))
            return Choice(*untried[0], "untried")
        known = [a for a in self.arms if (problem_class, a) in self.stats]
        if not known or rng.random() < EPSILON:
            arm = self.arms[int(rng.integers(len(self.arms)))]
            return Choice(*arm, "explore", exploration=True)
        arm = min(known, key=lambda a: (self.stats[(problem_class, a)][1], a[1]))
        return Choice(*arm, "greedy")

    def observe(self, feedback: Feedback) -> None:
        key = (feedback.problem_class, (feedback.process, feedback.budget_ms))
        n, mean = self.stats.get(key, (0, 0.0))
        self.stats[key] = (n + 1, mean + (feedback.error - mean) / (n + 1))
