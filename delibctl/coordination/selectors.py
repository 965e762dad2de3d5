"""Who picks the (process, budget) each cycle: the coordinator and the paper's controls.

``coordinated`` applies a section III rule to learned profiles; ``binary``, ``qualitative`` and
``quantitative`` always use one process (at its largest budget unless told); ``random`` picks a
process and then one of its budgets uniformly; ``oracle`` is the virtual best on the evaluation
measure (in hindsight, the arm with the least actual error each cycle); ``perfect`` knows the
true ball path at no cost: perfect prediction with our planner (not a ceiling: the reachability
ceiling, docs/decisions.md, is the one bound on interceptions).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from delibctl.config import LearningConfig
from delibctl.coordination import rules
from delibctl.coordination.profiles import Arm, ProfileTable, offered_budget
from delibctl.coordination.rules import RULE_NAMES, SelectionRule
from delibctl.registry import selector_names

SELECTOR_NAMES = selector_names()  # as installed when imported; registry.selector_names() is current
RULES = RULE_NAMES


@dataclass(frozen=True, slots=True)
class Choice:
    process: str
    budget_ms: float
    source: str  # where the choice came from: fixed, class, pooled, default, random, explore, ...
    exploration: bool = False
    # The probability with which the selector chose this arm this cycle (1: a deterministic
    # rule); stored with the acting sample, what off-policy evaluation weighs by.
    propensity: float = 1.0

    @property
    def arm(self) -> Arm:
        return (self.process, self.budget_ms)


@dataclass(frozen=True, slots=True)
class Feedback:
    """What a selector is told of a choice once its prediction has been scored (the evaluation
    measure's error, in m): enough for a selector that learns as it goes."""

    cycle: int
    t: float  # s into the trial, when the choice was made
    problem_class: int
    process: str
    budget_ms: float
    error: float
    modelled_ms: float
    exploration: bool


@dataclass(frozen=True)
class SelectorContext:
    """What a selector is built from (``Selector.build``): its registered name, the arms it may
    choose among (every budget of every process in use), the rule and learning settings, the
    profiles it may read, and a fixed budget if one was asked for."""

    name: str
    arms: tuple[Arm, ...]
    rule: SelectionRule = field(default_factory=SelectionRule)
    learning: LearningConfig | None = None
    profiles: ProfileTable = field(default_factory=ProfileTable)
    learn: bool = False
    budget_ms: float | None = None
    params: tuple[tuple[str, str], ...] = ()  # --param KEY=VALUE, for a selector that takes_params
    # What a selector that ``reads_samples`` was fitted to (its class's ``fit``), once per batch.
    fitted: Any = None


class Selector:
    """Chooses a (process, budget) each cycle; told the outcome of each choice by ``observe``.

    Class attributes say what is special about a selector, so the tool never asks its name:
    ``needs_truth`` (the trial computes the robot-free forecast for it), ``reads_profiles``
    (it is given a profile set), ``fixed`` (it stands for one process: a training run),
    ``learns_online`` (its choices depend on earlier trials' feedback, so a run's trials run
    one after another in one process), ``scores_all_arms`` (asked to, its cycles score every arm),
    ``reads_samples`` (its batch fits it once, by ``cls.fit(samples, context, classes=, seed=)``,
    from the training samples of its profile set, and hands the result in ``context.fitted``),
    ``reads_rule`` (it may read ``context.rule``: a robustness variant of the rule's tolerance
    re-runs it; one that does not is reused from the base study, experiments/reuse.py; a
    plugin that does not say is assumed to read it).
    """

    name = ""
    needs_truth = False
    reads_profiles = False
    fixed = False
    learns_online = False
    takes_params = False  # it reads SelectorContext.params (--param KEY=VALUE)
    reads_samples = False
    reads_rule = True
    # Whether, asked to (score_all_arms), its cycles score every arm: Cycle.run and
    # Cycle.hindsight_best do. A batch records from it what its trials score (experiments.scored).
    scores_all_arms = True

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        return cls()

    @classmethod
    def fit(cls, samples: np.ndarray, context: SelectorContext, *, classes: int, seed: int) -> Any:
        """What a selector that ``reads_samples`` is built from (``context.fitted``), learnt from
        training ``samples`` (``samples_for_runs(..., features=True)``); ``classes``: the class
        layout's count."""
        raise NotImplementedError(f"selector {cls.name!r} is not fitted from samples")

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        raise NotImplementedError

    def observe(self, feedback: Feedback) -> None:
        """The scored outcome of a choice this selector made (by default, ignored)."""

    def probabilities(self, problem_class: int) -> dict[Arm, float]:
        """The probability of each arm in this class as the selector stands now (off-policy
        evaluation's target policy). A selector that cannot say (it needs the true path, or
        its choices depend on more than the class) raises NotImplementedError."""
        raise NotImplementedError(f"selector {self.name!r} does not say its choice probabilities")

    def deliberate(self, cycle: Any) -> tuple[Choice, Any, list[Any]]:
        """One cycle: (the choice, the deliberation that acts, the deliberations to score).
        ``cycle`` (trial.Cycle) runs a process for a choice; a selector that needs more than a
        choice (the oracle, perfect) overrides this."""
        return cycle.run(self.choose(cycle.problem_class, cycle.rng))


class FixedSelector(Selector):
    """Always one process (a registered process's name is a selector of this kind)."""

    fixed = True
    reads_rule = False

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        budgets = [t for d, t in context.arms if d == context.name]
        if not budgets:
            raise ValueError(f"process {context.name!r} is not among the processes in use")
        if context.budget_ms is None:
            return cls(context.name, budgets[-1])
        return cls(context.name, offered_budget(context.name, context.budget_ms, budgets))

    def __init__(self, process: str, budget_ms: float) -> None:
        self.name = process
        self._choice = Choice(process, budget_ms, "fixed")

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        return self._choice

    def probabilities(self, problem_class: int) -> dict[Arm, float]:
        return {self._choice.arm: 1.0}


class RandomSelector(Selector):
    name = "random"
    reads_rule = False

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        return cls(context.arms)

    def __init__(self, arms: tuple[Arm, ...]) -> None:
        self._by_process: dict[str, list[float]] = {}
        for d, t in arms:
            self._by_process.setdefault(d, []).append(t)
        self._processes = list(self._by_process)

    def choose(self, problem_class: int, rng: np.random.Generator) -> Choice:
        d = self._processes[int(rng.integers(len(self._processes)))]
        budgets = self._by_process[d]
        return Choice(d, budgets[int(rng.integers(len(budgets)))], "random",
                      propensity=1.0 / (len(self._processes) * len(budgets)))

    def probabilities(self, problem_class: int) -> dict[Arm, float]:
        return {(d, t): 1.0 / (len(self._processes) * len(ts)) for d, ts in self._by_process.items() for t in ts}


class OracleSelector(Selector):
    """The virtual best on the evaluation measure: every arm scored in hindsight against the
    true path, the best one acts (ties to the cheaper arm)."""

    name = "oracle"
    needs_truth = True
    reads_rule = False

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        return cls(context.arms)

    def __init__(self, arms: tuple[Arm, ...]) -> None:
        self.arms = arms

    def deliberate(self, cycle: Any) -> tuple[Choice, Any, list[Any]]:
        return cycle.hindsight_best()


class PerfectSelector(Selector):
    """Predicts from the true future path at zero cost: perfect prediction with our planner."""

    name = "perfect"
    needs_truth = True
    reads_rule = False
    scores_all_arms = False  # Cycle.perfect scores its own prediction only, score_all_arms or not

    def deliberate(self, cycle: Any) -> tuple[Choice, Any, list[Any]]:
        return cycle.perfect()


class Coordinator(Selector):
    """Deliberative coordination over learned process profiles (section III).

    For the current class, an arm's Q is the class's own once it has ``min_count`` samples;
    otherwise the arm's pooled Q over all classes; an arm seen nowhere is left out. With no arm
    known at all, the default arm (the most accurate by design) is used. ``Choice.source``
    says which of these decided.
    """

    name = "coordinated"
    reads_profiles = True

    @classmethod
    def build(cls, context: SelectorContext) -> Selector:
        learning = context.learning
        quantitative = [a for a in context.arms if a[0] == "quantitative"]
        return cls(context.profiles, context.arms, context.rule,
                   min_count=learning.min_count if learning else 1,
                   epsilon=learning.epsilon if (learning and context.learn) else 0.0,
                   default=quantitative[-1] if quantitative else context.arms[-1])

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
            greedy = self.greedy(problem_class)
            p = self.epsilon / len(self.arms) + (1 - self.epsilon) * ((d, t) == greedy.arm)
            return Choice(d, t, "explore", exploration=True, propensity=p)
        greedy = self.greedy(problem_class)
        if self.epsilon > 0:  # the greedy arm is also drawn when exploring, with chance epsilon / arms
            greedy = replace(greedy, propensity=1 - self.epsilon + self.epsilon / len(self.arms))
        return greedy

    def probabilities(self, problem_class: int) -> dict[Arm, float]:
        out = {a: self.epsilon / len(self.arms) for a in self.arms} if self.epsilon > 0 else {}
        arm = self.greedy(problem_class).arm
        out[arm] = out.get(arm, 0.0) + 1.0 - self.epsilon
        return out

    def greedy(self, problem_class: int) -> Choice:
        """The rule's choice from the profiles (no exploration)."""
        table, source = self.table(problem_class)
        if not table:
            return Choice(*self.default, "default")
        # A name no rule has (only a hand-edited batch holds one) has always meant "tolerance".
        apply = rules.RULES.get(self.rule.name, rules.tolerance_rule)
        arm = apply(table, self.rule)
        return Choice(arm[0], arm[1], source[arm])
