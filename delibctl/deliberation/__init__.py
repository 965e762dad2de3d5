"""The deliberative layer: three ball predictors behind one interface (section IV.A)."""

from __future__ import annotations

from delibctl.config import Config
from delibctl.deliberation.base import Deliberation, DeliberativeProcess, InterceptionPlan
from delibctl.deliberation.knowledge import Knowledge, acquire
from delibctl.registry import PROCESSES

# The paper's three, in order of cost; every process the tool knows is ``PROCESSES.names()``.
PROCESS_NAMES = PROCESSES.builtin_names()

__all__ = [
    "PROCESS_NAMES", "Deliberation", "DeliberativeProcess", "InterceptionPlan", "Knowledge",
    "build_processes",
]


def build_processes(cfg: Config, knowledge: Knowledge | None = None,
                    names: tuple[str, ...] | None = None) -> dict[str, DeliberativeProcess]:
    """The processes ``names`` (default: the paper's three, in order of cost), each built by its
    registered class, with the collision knowledge acquired for ``cfg`` if one needs it and
    it was not given."""
    classes = {name: PROCESSES.load(name) for name in (PROCESS_NAMES if names is None else names)}
    kb = knowledge
    if kb is None and any(c.needs_knowledge for c in classes.values()):
        kb = acquire(cfg.world, cfg.processes, cfg.knowledge)
    out: dict[str, DeliberativeProcess] = {}
    for name, cls in classes.items():
        process = cls.build(cfg, kb)
        process.name = name  # the registered name is the one stored and shown
        out[name] = process
    return out
