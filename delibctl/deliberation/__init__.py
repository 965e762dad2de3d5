"""The deliberative layer: three ball predictors behind one interface (section IV.A)."""

from __future__ import annotations

from delibctl.config import Config
from delibctl.deliberation.base import Deliberation, DeliberativeProcess, InterceptionPlan
from delibctl.deliberation.binary import BinaryProcess
from delibctl.deliberation.knowledge import Knowledge, acquire
from delibctl.deliberation.qualitative import QualitativeProcess
from delibctl.deliberation.quantitative import QuantitativeProcess

PROCESS_NAMES = ("binary", "qualitative", "quantitative")

__all__ = [
    "PROCESS_NAMES", "Deliberation", "DeliberativeProcess", "InterceptionPlan", "Knowledge",
    "build_processes",
]


def build_processes(cfg: Config, knowledge: Knowledge | None = None) -> dict[str, DeliberativeProcess]:
    """The three processes, in order of cost, with knowledge acquired for ``cfg`` if not given."""
    kb = knowledge if knowledge is not None else acquire(cfg.world, cfg.processes, cfg.knowledge)
    return {
        "binary": BinaryProcess(cfg.world, cfg.processes),
        "qualitative": QualitativeProcess(cfg.world, cfg.processes, kb),
        "quantitative": QuantitativeProcess(cfg.world, cfg.processes, kb),
    }
