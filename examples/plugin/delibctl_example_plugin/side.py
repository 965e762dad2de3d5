"""A problem feature: which side of the goalie the ball is on (left or right of the robot).

The paper's five features do not say where the ball is across the field; a researcher who
suspects that matters (the goal mouth is not symmetric for a robot near one post) adds this
one to ``perception.features`` in a config file::

    [perception]
    features = ["distance", "speed", "wall", "object", "direction", "side"]

which doubles the classes to 144. A profile set learnt under that layout records it, and is
refused under the paper's layout (and the paper's sets under this one).
"""

from __future__ import annotations

from delibctl.perception.features import Percept, ProblemFeature


class SideFeature(ProblemFeature):
    values = ("left", "right")

    def measure(self, percept: Percept) -> int:
        return int(percept.obs.ball_position[0] >= percept.obs.robot_position[0])
