"""Who picks the (process, budget) each cycle: the coordinator and the paper's controls.

``coordinated`` applies a section III rule to learned profiles; ``binary``, ``qualitative`` and
``quantitative`` always use one process (at its largest budget unless told); ``random`` picks a
process and then one of its budgets uniformly; ``oracle`` is the virtual best on the evaluation
measure (in hindsight, the arm with the least actual error each cycle); ``perfect`` knows the
true ball path at no cost: perfect prediction with our planner (not a ceiling: the reachability
ceiling, docs/decisions.md, is the one bound on interceptions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delibctl.coordination import rules
from delibctl.coordination.profiles import Arm, ProfileTable

SELECTOR_NAMES = ("coordinated", "binary", "qualitative", "quantitative", "random", "oracle", "perfect")
RULES = ("tolerance", "best", "deadline", "quality")


@dataclass(frozen=True, slots=True)
class Choice:
    process: str
    budget_ms: float
    source: str  # where the choice came from: fixed, class, pooled, default, random, explore, ...
    exploration: bool = False

    @property
    def arm(self) -> Arm:
        return (self.process, self.budget_ms)


@dataclass(frozen=True, slots=True)
class SelectionRule:
    """Which section III rule the coordinator applies, with its parameter."""

    name: str = "tolerance"
    tolerance: float = 0.1  # m, for "tolerance" (LearningConfig.tolerance sets it in runs)
    deadline_ms: float = float("inf")  # for "deadline"
    quality: float = 0.0  # m of expected error, for "quality"


class Selector:
    name = ""
    needs_truth = False  # oracle and perfect need the robot-free forecast of the trial

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        raise NotImplementedError


class FixedSelector(Selector):
    def __init__(self, process: str, budget_ms: float) -> None:
        self.name = process
        self._choice = Choice(process, budget_ms, "fixed")

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        return self._choice


class RandomSelector(Selector):
    name = "random"

    def __init__(self, arms: tuple[Arm, ...]) -> None:
        self._by_process: dict[str, list[float]] = {}
        for d, t in arms:
            self._by_process.setdefault(d, []).append(t)
        self._processes = list(self._by_process)

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        d = self._processes[int(rng.integers(len(self._processes)))]
        budgets = self._by_process[d]
        return Choice(d, budgets[int(rng.integers(len(budgets)))], "random")


class OracleSelector(Selector):
    """Marker: the trial loop scores every arm against the truth and takes the best."""

    name = "oracle"
    needs_truth = True

    def __init__(self, arms: tuple[Arm, ...]) -> None:
        self.arms = arms


class PerfectSelector(Selector):
    """Marker: the trial loop predicts from the true future path at zero cost."""

    name = "perfect"
    needs_truth = True


class Coordinator(Selector):
    """Deliberative coordination over learned process profiles (section III).

    For the current class, an arm's Q is the class's own once it has ``min_count`` samples;
    otherwise the arm's pooled Q over all classes; an arm seen nowhere is left out. With no arm
    known at all, the default arm (the most accurate by design) is used. ``Choice.source``
    says which of these decided.
    """

    name = "coordinated"

    def __init__(
        self,
        profiles: ProfileTable,
        arms: tuple[Arm, ...],
        rule: SelectionRule,
        *,
        min_count: int = 1,
        epsilon: float = 0.0,
        default: Arm,
    ) -> None:
        self.profiles = profiles
        self.arms = arms
        self.rule = rule
        self.min_count = min_count
        self.epsilon = epsilon
        self.default = default

    def table(self, problem_class: int) -> tuple[dict[Arm, float], dict[Arm, str]]:
        table: dict[Arm, float] = {}
        source: dict[Arm, str] = {}
        for d, t in self.arms:
            own = self.profiles.get((problem_class, d, t))
            if own.count >= self.min_count:
                table[(d, t)], source[(d, t)] = own.q, "class"
                continue
            pooled = self.profiles.pooled((d, t))
            if pooled.count:
                table[(d, t)], source[(d, t)] = pooled.q, "pooled"
        return table, source

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        if self.epsilon > 0 and rng.random() < self.epsilon:
            d, t = self.arms[int(rng.integers(len(self.arms)))]
            return Choice(d, t, "explore", exploration=True)
        table, source = self.table(problem_class)
        if not table:
            return Choice(*self.default, "default")
        r = self.rule
        arm: Arm | None
        if r.name == "best":
            arm = rules.best_quality(table)
        elif r.name == "deadline":
            arm = rules.best_by_deadline(table, r.deadline_ms)
            if arm is None:  # nothing known is ready in time: the cheapest arm known
                arm = min(table, key=lambda a: (a[1], table[a]))
        elif r.name == "quality":
            arm = rules.fastest_reaching(table, r.quality)
            if arm is None:  # no arm reaches k: the best there is
                arm = rules.best_quality(table)
        else:
            arm = rules.cheapest_near_best(table, r.tolerance)
        return Choice(arm[0], arm[1], source[arm])
