"""The qualitative process: a sign calculus over observed collisions (Figure 7, de Kleer).

Each of its ~100 elements says: a ball moving with signs (sx, sy) that meets a contact normal
with signs (nx, ny) leaves with signs (sx', sy'), keeping a share of its speed. A query
examines every element, takes those whose signs match best (fewest differing signs) and the
outcome most of them agree on; the predicted velocity keeps the incoming components'
magnitudes with the outcome's signs, scaled to the elements' mean speed ratio.
"""

from __future__ import annotations

import math

import numpy as np

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.deliberation.base import DeliberativeProcess, Vec
from delibctl.deliberation.knowledge import Knowledge, as_arrays


def signs(v: np.ndarray, deadband: float) -> np.ndarray:
    """Row-wise sign of each component, 0 when it is under ``deadband`` of the row's length."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    s = np.sign(v)
    s[np.abs(v) <= deadband * norm] = 0
    return s.astype(np.int8)


class QualitativeProcess(DeliberativeProcess):
    name = "qualitative"

    def __init__(self, world: WorldConfig, processes: ProcessConfig, knowledge: Knowledge) -> None:
        super().__init__(world, processes)
        cases = knowledge.qualitative_cases
        self.elements = len(cases)
        v, n, r = as_arrays(cases)
        db = processes.sign_deadband
        self._keys = np.concatenate([signs(v, db), signs(n, db)], axis=1)
        self._outcomes = signs(r, db)
        self._ratio = np.linalg.norm(r, axis=1) / np.maximum(np.linalg.norm(v, axis=1), 1e-12)
        self._deadband = db

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        key = signs(np.array([[*velocity], [*normal]]), self._deadband).reshape(4)
        distance = (self._keys != key).sum(axis=1)
        match = np.flatnonzero(distance == distance.min())
        outcomes = self._outcomes[match]
        # The outcome most matching elements agree on (ties: the earliest observed).
        uniq, first, counts = np.unique(outcomes, axis=0, return_index=True, return_counts=True)
        best = max(range(len(uniq)), key=lambda i: (counts[i], -first[i]))
        sx, sy = int(uniq[best][0]), int(uniq[best][1])
        ratio = float(self._ratio[match][(outcomes == uniq[best]).all(axis=1)].mean())
        vx, vy = abs(velocity[0]) * sx, abs(velocity[1]) * sy
        norm = math.hypot(vx, vy)
        speed = math.hypot(*velocity) * ratio
        if norm < 1e-12:
            return (0.0, 0.0)
        return (vx / norm * speed, vy / norm * speed)
