"""``specular``: every collision a mirror reflection, the speed scaled by one restitution.

No knowledge is consulted (unlike the paper's qualitative and quantitative processes): the
response is the textbook law for an ideal elastic wall, with one coefficient for every
surface. It reasons through collisions, so its deeper budgets see further, and it is cheap:
Figure 8's time model with ``ELEMENTS`` elements examined per collision.
"""

from __future__ import annotations

from delibctl.deliberation.base import DeliberativeProcess, Vec

RESTITUTION = 0.8  # the share of the speed kept by a bounce (one value for walls and players)
ELEMENTS = 20  # the cost model's "elements examined" per collision: 10 + 2 ms per collision


class SpecularProcess(DeliberativeProcess):
    name = "specular"
    elements = ELEMENTS

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        vx, vy = velocity
        nx, ny = normal
        along = vx * nx + vy * ny
        return (RESTITUTION * (vx - 2 * along * nx), RESTITUTION * (vy - 2 * along * ny))
