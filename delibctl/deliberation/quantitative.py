"""The quantitative process: numeric collision cases, nearest match (Figure 7).

Each of its ~300 elements is an observed collision (vx, vy), (nx, ny) -> (vx', vy'). A query
examines every element, takes the nearest (velocity in units of 8 m/s, normal as is) and
applies that collision's normal and tangential velocity ratios in the current contact frame.
"""

from __future__ import annotations

import numpy as np

from delibctl.config import ProcessConfig, WorldConfig
from delibctl.deliberation.base import DeliberativeProcess, Vec
from delibctl.deliberation.knowledge import Knowledge, as_arrays

SPEED_SCALE = 8.0  # m/s: makes velocity and normal distances comparable when matching


class QuantitativeProcess(DeliberativeProcess):
    name = "quantitative"

    def __init__(self, world: WorldConfig, processes: ProcessConfig, knowledge: Knowledge) -> None:
        super().__init__(world, processes)
        cases = knowledge.quantitative_cases
        self.elements = len(cases)
        v, n, r = as_arrays(cases)
        self._features = np.concatenate([v / SPEED_SCALE, n], axis=1)
        t = np.stack([-n[:, 1], n[:, 0]], axis=1)
        vn, vt = (v * n).sum(1), (v * t).sum(1)
        rn, rt = (r * n).sum(1), (r * t).sum(1)
        self._e_normal = np.clip(-rn / np.where(np.abs(vn) > 1e-9, vn, -1e-9), 0.0, 1.2)
        small = np.abs(vt) < 0.05 * np.linalg.norm(v, axis=1)
        self._e_tangent = np.where(small, 1.0, np.clip(rt / np.where(small, 1.0, vt), 0.0, 1.2))
        # The query below works on feature columns (contiguous) and plain-float ratio lists:
        # half the numpy calls of a row-wise ((F - q) ** 2).sum(axis=1), the same sums in the
        # same order (bit-identical distances), and no numpy scalars per collision.
        self._columns = tuple(np.ascontiguousarray(self._features[:, j]) for j in range(4))
        self._normal_ratio: list[float] = self._e_normal.tolist()
        self._tangent_ratio: list[float] = self._e_tangent.tolist()

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        fvx, fvy, fnx, fny = self._columns
        d = (fvx - velocity[0] / SPEED_SCALE) ** 2
        d += (fvy - velocity[1] / SPEED_SCALE) ** 2
        d += (fnx - normal[0]) ** 2
        d += (fny - normal[1]) ** 2
        i = int(d.argmin())
        nx, ny = normal
        tx, ty = -ny, nx
        vn = velocity[0] * nx + velocity[1] * ny
        vt = velocity[0] * tx + velocity[1] * ty
        on, ot = -self._normal_ratio[i] * vn, self._tangent_ratio[i] * vt
        return (on * nx + ot * tx, on * ny + ot * ty)
