"""What the qualitative and quantitative processes have in common: each examines a case base,
the first of the acquired collision cases (Figure 7), and indexes them once when it is built.

A case-base process named N finds its size in the setting ``processes.N_elements`` and its
cases in ``Knowledge.N_cases`` (config.ProcessConfig and knowledge.Knowledge name both)."""

from __future__ import annotations

import numpy as np

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.deliberation.base import DeliberativeProcess
from delibctl.deliberation.knowledge import Case, Knowledge, as_arrays


class CaseBaseProcess(DeliberativeProcess):
    """A process over its case base: its ``elements`` are as many cases as the knowledge holds
    for it, and :meth:`index_cases` prepares them for its queries."""

    needs_knowledge = True

    @classmethod
    def elements_of(cls, processes: ProcessConfig) -> int:
        elements: int = getattr(processes, f"{cls.name}_elements")
        return elements

    def __init__(self, world: WorldConfig, processes: ProcessConfig, knowledge: Knowledge) -> None:
        super().__init__(world, processes)
        cases: tuple[Case, ...] = getattr(knowledge, f"{self.name}_cases")
        self.elements = len(cases)
        self.index_cases(processes, *as_arrays(cases))

    def index_cases(self, processes: ProcessConfig, v: np.ndarray, n: np.ndarray, r: np.ndarray) -> None:
        """Prepare the cases (incoming velocities ``v``, contact normals ``n``, outgoing
        velocities ``r``, one row a case) for the queries."""
        raise NotImplementedError
