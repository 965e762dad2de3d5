"""What the qualitative and quantitative processes have in common: each examines a case base,
the first of the acquired collision cases (Figure 7), and indexes them once when it is built."""

from __future__ import annotations

import numpy as np

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.deliberation.base import DeliberativeProcess
from delibctl.deliberation.knowledge import Case, as_arrays


class CaseBaseProcess(DeliberativeProcess):
    """A process over ``cases``: its ``elements`` are as many as it is given, and
    :meth:`index_cases` prepares them for its queries."""

    needs_knowledge = True

    def __init__(self, world: WorldConfig, processes: ProcessConfig, cases: tuple[Case, ...]) -> None:
        super().__init__(world, processes)
        self.elements = len(cases)
        self.index_cases(processes, *as_arrays(cases))

    def index_cases(self, processes: ProcessConfig, v: np.ndarray, n: np.ndarray, r: np.ndarray) -> None:
        """Prepare the cases (incoming velocities ``v``, contact normals ``n``, outgoing
        velocities ``r``, one row a case) for the queries."""
        raise NotImplementedError
