"""The quantitative process: numeric collision cases, nearest match (Figure 7).

Each of its ~300 elements is an observed collision (vx, vy), (nx, ny) -> (vx', vy'), as in the
paper's example (2.0, -10.0), (-0.71, 0.71) -> (-7.7, -2.1). A query examines every element
and takes the nearest (velocity in units of 8 m/s, normal as is); the prediction through the
collision is that element's *stored outcome*, adapted to the query in the documented way of
``processes.case_adaptation`` (default "rotate-scale": turned by the angle from the element's
contact normal to the query's, and scaled by the ratio of the incoming speeds). No reflection
law is worked out in the query's contact frame: how close the nearest element is decides how
accurate the prediction is, so fewer elements predict worse (docs/decisions.md, "knowledge").
The one exception is "exact", a reference for ``delibctl decompose``: the exact law of a static,
frictionless obstacle instead of the stored outcome (the elements are still examined).
"""

from __future__ import annotations

import math

import numpy as np

from delibctl.config import ProcessConfig
from delibctl.deliberation.base import Vec
from delibctl.deliberation.casebase import CaseBaseProcess

SPEED_SCALE = 8.0  # m/s: makes velocity and normal distances comparable when matching


class QuantitativeProcess(CaseBaseProcess):
    name = "quantitative"

    def index_cases(self, processes: ProcessConfig, v: np.ndarray, n: np.ndarray, r: np.ndarray) -> None:
        features = np.concatenate([v / SPEED_SCALE, n], axis=1)
        # Feature columns (contiguous) and plain-float lists: the query below makes a handful
        # of numpy calls and no numpy scalars per collision.
        self._columns = tuple(np.ascontiguousarray(features[:, j]) for j in range(4))
        self._outcomes: list[tuple[float, float]] = [(float(x), float(y)) for x, y in r]
        self._normals: list[tuple[float, float]] = [(float(x), float(y)) for x, y in n]
        self._speeds: list[float] = [max(math.hypot(float(x), float(y)), 1e-12) for x, y in v]
        self._adaptation = processes.case_adaptation

    def match(self, velocity: Vec, normal: Vec) -> int:
        """Index of the element nearest to the query (every element is examined)."""
        fvx, fvy, fnx, fny = self._columns
        d = (fvx - velocity[0] / SPEED_SCALE) ** 2
        d += (fvy - velocity[1] / SPEED_SCALE) ** 2
        d += (fnx - normal[0]) ** 2
        d += (fny - normal[1]) ** 2
        return int(d.argmin())

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        i = self.match(velocity, normal)
        mode = self._adaptation
        if mode == "exact":
            # The match above is still made: the process examines its elements as Figure 8
            # charges it (and spends the wall time it would), only the outcome is the law's.
            return exact_response(velocity, normal, self.world.restitution)
        ox, oy = self._outcomes[i]
        if mode == "none":
            return (ox, oy)
        scale = math.hypot(velocity[0], velocity[1]) / self._speeds[i]
        if mode == "rotate-scale":
            # Turn the stored outcome by the angle from the element's normal to the query's.
            ex, ey = self._normals[i]
            nx, ny = normal
            c, s = ex * nx + ey * ny, ex * ny - ey * nx
            norm = math.hypot(c, s)
            if norm > 1e-12:
                c, s = c / norm, s / norm
                ox, oy = c * ox - s * oy, s * ox + c * oy
        return (ox * scale, oy * scale)


def exact_response(velocity: Vec, normal: Vec, restitution: float) -> Vec:
    """The ball off a static, frictionless obstacle: the tangential component is kept and the
    normal one reversed, scaled by ``restitution`` (``normal`` points out of the obstacle).
    What the simulator does at a wall or a player (pymunk, friction 0, the obstacle's
    elasticity 1); a ball not moving into the obstacle is left as it is."""
    vx, vy = velocity
    nx, ny = normal
    into = min(vx * nx + vy * ny, 0.0)
    k = (1.0 + restitution) * into
    return (vx - k * nx, vy - k * ny)
