"""The named seams: which predictors (processes) and selectors exist, by name.

A name maps to ``"module:attribute"`` (Gymnasium's ``register(id, entry_point=...)``), loaded
only when asked for, so importing this module imports nothing heavy. The built-ins register
here exactly as a third party does; a third party registers through the entry-point groups
``delibctl.processes``, ``delibctl.selectors``, ``delibctl.features``, ``delibctl.learners`` and
``delibctl.study_kinds`` of its own package::

    [project.entry-points."delibctl.processes"]
    noisy = "my_pkg.noisy:NoisyProcess"

or, in a notebook, ``PROCESSES.register("noisy", NoisyProcess)``. Every list of names the
tool shows (the CLI's choices, its help, a study's batches) comes from here.

A process class is built by ``cls.build(cfg, knowledge)``; its class attribute
``needs_knowledge`` says whether it uses the collision knowledge (so it is acquired only when
some process does). A selector class is built by ``cls.build(context)`` (see
``coordination.selectors.SelectorContext``); what is special about one (reads the truth, reads
profiles, stands for one fixed process) is said by its class attributes, never by its name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Any

from delibctl.parsing import unknown


PROCESS_GROUP = "delibctl.processes"
SELECTOR_GROUP = "delibctl.selectors"
FEATURE_GROUP = "delibctl.features"
STUDY_KIND_GROUP = "delibctl.study_kinds"
LEARNER_GROUP = "delibctl.learners"


class RegistryError(ValueError):
    """An unknown name, a clash, or an entry point that does not load."""


class Registry:
    """Names to objects of one kind, built-ins first (in the order given), then plugins."""

    def __init__(self, kind: str, group: str, builtins: dict[str, str]) -> None:
        self.kind, self.group = kind, group
        self._targets: dict[str, str | Any] = dict(builtins)
        self._builtin = tuple(builtins)
        self._loaded: dict[str, Any] = {}
        self._discovered = False

    # -- registering -------------------------------------------------------------------
    def register(self, name: str, entry_point: str | Any, *, replace: bool = False) -> None:
        """Register ``name`` for ``entry_point`` (``"module:attr"`` or the object itself)."""
        if not name or not name.replace("-", "_").replace(".", "_").isidentifier():
            raise RegistryError(f"{self.kind} name {name!r}: letters, digits, '_', '-' or '.', not starting with a digit")
        self._discover()
        if name in self._targets and not replace:
            raise RegistryError(f"{self.kind} {name!r} is registered already (pass replace=True to replace it)")
        self._targets[name] = entry_point
        self._loaded.pop(name, None)

    def unregister(self, name: str) -> None:
        if name in self._builtin:
            raise RegistryError(f"{self.kind} {name!r} is built in and cannot be removed")
        self._targets.pop(name, None)
        self._loaded.pop(name, None)

    def _discover(self) -> None:
        """The installed packages' entry points of this group, once (the first time names are asked)."""
        if self._discovered:
            return
        self._discovered = True
        from importlib.metadata import entry_points

        for ep in sorted(entry_points(group=self.group), key=lambda e: e.name):
            if ep.name in self._builtin:
                continue  # a plugin cannot shadow a built-in: the paper's names mean the paper's things
            self._targets.setdefault(ep.name, ep.value)

    # -- reading -----------------------------------------------------------------------
    def names(self) -> tuple[str, ...]:
        self._discover()
        plugins = sorted(n for n in self._targets if n not in self._builtin)
        return (*self._builtin, *plugins)

    def builtin_names(self) -> tuple[str, ...]:
        return self._builtin

    def __contains__(self, name: object) -> bool:
        self._discover()
        return name in self._targets

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def load(self, name: str) -> Any:
        """The registered object (a class), importing its module on first use."""
        if name not in self:
            raise RegistryError(f"{unknown(self.kind, name, self.names())}")
        if name not in self._loaded:
            target = self._targets[name]
            self._loaded[name] = _resolve(target, f"{self.kind} {name!r}") if isinstance(target, str) else target
        return self._loaded[name]

    def check(self, name: str, option: str | None = None) -> str:
        """``name`` if registered; otherwise the one-line error every command gives."""
        if name not in self:
            where = f"{option}: " if option else ""
            raise RegistryError(f"{where}{unknown(self.kind, name, self.names())}")
        return name


def _resolve(target: str, what: str) -> Any:
    module, _, attr = target.partition(":")
    try:
        obj: Any = importlib.import_module(module)
        for part in filter(None, attr.split(".")):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise RegistryError(f"{what}: cannot load {target!r} ({exc})") from None
    return obj


# The paper's three predictors, in order of cost (section IV.A).
PROCESSES = Registry("process", PROCESS_GROUP, {
    "binary": "delibctl.deliberation.binary:BinaryProcess",
    "qualitative": "delibctl.deliberation.qualitative:QualitativeProcess",
    "quantitative": "delibctl.deliberation.quantitative:QuantitativeProcess",
})

# Who chooses each cycle. A registered process is a selector too (``fixed``: always it), so the
# selectors the tool offers are these, with every process after ``coordinated``.
SELECTORS = Registry("selector", SELECTOR_GROUP, {
    "coordinated": "delibctl.coordination.selectors:Coordinator",
    "random": "delibctl.coordination.selectors:RandomSelector",
    "oracle": "delibctl.coordination.selectors:OracleSelector",
    "perfect": "delibctl.coordination.selectors:PerfectSelector",
    # Online coordination policies (issue 14): learn from their own feedback as they act.
    "epsilon-greedy": "delibctl.coordination.policies:EpsilonGreedy",
    "ucb1": "delibctl.coordination.policies:UCB1",
    "discounted-ucb": "delibctl.coordination.policies:DiscountedUCB",
    "sliding-ucb": "delibctl.coordination.policies:SlidingUCB",
    "softmax": "delibctl.coordination.policies:Softmax",
    "thompson": "delibctl.coordination.policies:Thompson",
    # Issue 29: the coordinator over classes learnt from the training samples' raw features.
    "learnt": "delibctl.coordination.learnt:LearntCoordinator",
})
FIXED = "delibctl.coordination.selectors:FixedSelector"

# The problem features the preprocessor can measure (Figure 9); ``perception.features`` picks
# which, in which order (perception.layout). A feature class is built by
# ``cls.build(perception, world)`` (see perception.features.ProblemFeature).
FEATURES = Registry("feature", FEATURE_GROUP, {
    "distance": "delibctl.perception.features:Distance",
    "speed": "delibctl.perception.features:Speed",
    "wall": "delibctl.perception.features:WallCollision",
    "object": "delibctl.perception.features:ObjectCollision",
    "direction": "delibctl.perception.features:Direction",
    "arrival": "delibctl.perception.features:Arrival",
})

# The selection core's learners (delibctl.selection): features and past losses in, a model
# that chooses an arm out. ``aslib evaluate --selector`` and the ``learnt`` coordinator build
# them by name; a learner class is built with its hyperparameters as keywords.
LEARNERS = Registry("learner", LEARNER_GROUP, {
    "bins": "delibctl.selection.classes:BinsLearner",
    "sbs": "delibctl.selection.classes:SingleBest",
    "regression": "delibctl.selection.forests:Regression",
    "linear": "delibctl.selection.forests:Linear",
    "classification": "delibctl.selection.forests:Classification",
    "pairwise": "delibctl.selection.forests:Pairwise",
    "pairregr": "delibctl.selection.pairregr:PairRegression",
    "svm": "delibctl.selection.forests:SupportVectors",
    "partition": "delibctl.selection.partition:Partition",
    "knn": "delibctl.selection.neighbours:Neighbours",
    "auto": "delibctl.selection.crossval:Auto",
    "ensemble": "delibctl.selection.ensemble:Ensemble",
    "stack": "delibctl.selection.stack:Stack",
})

# What a row of the store's studies table can be that a user reports (its ``kind`` column); a
# kind class is a delibctl.kinds.base.StudyKind, built with no arguments. A row of a kind not
# registered here (a plugin's, uninstalled) is listed by nothing and reported by nothing.
STUDY_KINDS = Registry("study kind", STUDY_KIND_GROUP, {
    "study": "delibctl.kinds.reproduce:ReproduceStudy",
    "group": "delibctl.kinds.reproduce:ReplicateGroup",
    "train": "delibctl.kinds.batches:TrainBatch",
    "evaluate": "delibctl.kinds.batches:EvaluateBatch",
    "sweep": "delibctl.kinds.sweep:SweepKind",
    "sensitivity": "delibctl.kinds.sensitivity:SensitivityKind",
    "seeds": "delibctl.kinds.seeds:SeedsKind",
})



def process_names() -> tuple[str, ...]:
    return PROCESSES.names()


def selector_names() -> tuple[str, ...]:
    """Every selector: the coordinator, one per process (fixed), then the other selectors."""
    others = SELECTORS.names()
    return (others[0], *PROCESSES.names(), *others[1:])


def selector_class(name: str) -> Any:
    if name in PROCESSES and name not in SELECTORS:
        return _resolve(FIXED, "selector 'fixed'")
    if name not in SELECTORS:
        raise RegistryError(f"{unknown('selector', name, selector_names())}")
    return SELECTORS.load(name)


def fixed_selector_names() -> tuple[str, ...]:
    """The selectors that stand for one process (those a --budget applies to)."""
    return tuple(n for n in selector_names() if selector_class(n).fixed)


def check_selector(name: str, option: str | None = None) -> str:
    if name not in selector_names():
        where = f"{option}: " if option else ""
        raise RegistryError(f"{where}{unknown('selector', name, selector_names())}")
    return name


def choices_help(names: Callable[[], tuple[str, ...]]) -> str:
    """``a, b or c``: for help texts, from the registry."""
    ns = names()
    return ", ".join(ns[:-1]) + f" or {ns[-1]}" if len(ns) > 1 else ns[0]
