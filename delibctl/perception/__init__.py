"""The preprocessor (Figure 3): percepts -> problem features (Figure 9) -> a problem class.

The features and their order are a setting (``perception.features``), each a registered class
(:mod:`delibctl.perception.features`); the paper's five make 72 classes (:data:`PAPER_LAYOUT`),
the default adds the arrival feature (issue 26): 216.
"""

from __future__ import annotations

from delibctl.config import PerceptionConfig, WorldConfig
from delibctl.perception.features import Distance, Percept, ProblemFeature, Speed
from delibctl.perception.layout import PAPER_FEATURES, PAPER_LAYOUT, ClassLayout, ProblemClass, layout_of
from delibctl.world.scene import Scene
from delibctl.world.simulator import Observation

__all__ = [
    "CLASS_COUNT", "FEATURES", "PAPER_FEATURES", "PAPER_LAYOUT", "ClassLayout", "Percept", "Preprocessor", "ProblemClass",
    "ProblemFeature", "class_label", "layout_of",
]

FEATURES = PAPER_LAYOUT.names
CLASS_COUNT = PAPER_LAYOUT.count
DISTANCE = Distance.values
SPEED = Speed.values


def class_label(index: int, layout: ClassLayout = PAPER_LAYOUT) -> str:
    """A class's name: its bins in the layout's order (:meth:`ClassLayout.label`).

    >>> class_label(PAPER_LAYOUT.index((2, 2, 1, 0, 1)))
    'far/fast/wall/no-object/towards'
    """
    return layout.label(index)


class Preprocessor:
    """Computes the problem class of an observation (needs only the static scene)."""

    def __init__(self, perception: PerceptionConfig, world: WorldConfig, scene: Scene) -> None:
        self.cfg = perception
        self.world = world
        self.scene = scene
        self.layout = layout_of(perception, world)

    def classify(self, obs: Observation) -> ProblemClass:
        percept = Percept(obs, self.scene, self.world, self.cfg.lookahead)
        return ProblemClass(self.layout, tuple(f.measure(percept) for f in self.layout.features))

    def measure(self, obs: Observation) -> tuple[ProblemClass, tuple[float, ...]]:
        """The class and the raw measurements behind its bins (each feature's ``raw``, in the
        layout's order): what the samples store and a learnt coordinator reads (issue 29)."""
        percept = Percept(obs, self.scene, self.world, self.cfg.lookahead)
        feats = self.layout.features
        return (ProblemClass(self.layout, tuple(f.measure(percept) for f in feats)),
                tuple(f.raw(percept) for f in feats))
