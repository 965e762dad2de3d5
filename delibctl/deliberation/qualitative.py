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

from delibctl.config import ProcessConfig
from delibctl.deliberation.base import Vec
from delibctl.deliberation.casebase import CaseBaseProcess


def signs(v: np.ndarray, deadband: float) -> np.ndarray:
    """Row-wise sign of each component, 0 when it is under ``deadband`` of the row's length."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    s = np.sign(v)
    s[np.abs(v) <= deadband * norm] = 0
    return s.astype(np.int8)


class QualitativeProcess(CaseBaseProcess):
    name = "qualitative"

    def index_cases(self, processes: ProcessConfig, v: np.ndarray, n: np.ndarray, r: np.ndarray) -> None:
        db = processes.sign_deadband
        self._keys = np.concatenate([signs(v, db), signs(n, db)], axis=1)
        self._outcomes = signs(r, db)
        self._ratio = np.linalg.norm(r, axis=1) / np.maximum(np.linalg.norm(v, axis=1), 1e-12)
        self._deadband = db
        # The query's answer depends only on its four signs (3^4 = 81 keys): each is worked out
        # once by the sign calculus below and remembered, so the ~100 elements are examined once
        # per key per process rather than once per collision (the modelled time is unchanged).
        self._answers: dict[tuple[int, int, int, int], tuple[int, int, float]] = {}

    def _key(self, velocity: Vec, normal: Vec) -> tuple[int, int, int, int]:
        """signs() of the two vectors in plain floats (the same operations, so the same signs)."""
        db = self._deadband
        vx, vy = velocity
        nx, ny = normal
        vd = db * math.sqrt(vx * vx + vy * vy)
        nd = db * math.sqrt(nx * nx + ny * ny)
        return (
            0 if abs(vx) <= vd else (1 if vx > 0 else -1),
            0 if abs(vy) <= vd else (1 if vy > 0 else -1),
            0 if abs(nx) <= nd else (1 if nx > 0 else -1),
            0 if abs(ny) <= nd else (1 if ny > 0 else -1),
        )

    def _answer(self, key: tuple[int, int, int, int]) -> tuple[int, int, float]:
        """(outcome sign x, sign y, mean speed ratio) for a query key: the sign calculus."""
        distance = (self._keys != np.array(key, dtype=np.int8)).sum(axis=1)
        match = np.flatnonzero(distance == distance.min())
        outcomes = self._outcomes[match]
        # The outcome most matching elements agree on (ties: the earliest observed).
        uniq, first, counts = np.unique(outcomes, axis=0, return_index=True, return_counts=True)
        best = max(range(len(uniq)), key=lambda i: (counts[i], -first[i]))
        sx, sy = int(uniq[best][0]), int(uniq[best][1])
        ratio = float(self._ratio[match][(outcomes == uniq[best]).all(axis=1)].mean())
        return sx, sy, ratio

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        key = self._key(velocity, normal)
        answer = self._answers.get(key)
        if answer is None:
            answer = self._answers[key] = self._answer(key)
        sx, sy, ratio = answer
        vx, vy = abs(velocity[0]) * sx, abs(velocity[1]) * sy
        norm = math.hypot(vx, vy)
        speed = math.hypot(*velocity) * ratio
        if norm < 1e-12:
            return (0.0, 0.0)
        return (vx / norm * speed, vy / norm * speed)
