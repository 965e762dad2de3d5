"""The binary process: will the ball's straight path reach the goal, yes or no (section IV.A).

It needs no knowledge and reasons through no collision: at the first wall or player on the
path it can predict no further (its prediction stays at that contact) and makes no plan.
"""

from __future__ import annotations

from delibctl.config import ProcessConfig
from delibctl.deliberation.base import DeliberativeProcess, Vec


class BinaryProcess(DeliberativeProcess):
    name = "binary"
    elements = 0

    @classmethod
    def links_of(cls, processes: ProcessConfig) -> tuple[int, ...]:
        return (0,)  # Figure 8: 10 ms, overhead only

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:  # pragma: no cover
        raise AssertionError("the binary process never reasons through a collision")
