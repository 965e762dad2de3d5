"""The class layout: which features, in which order, make the problem classes.

A class is one valuation of the features (Figure 1); its index is the mixed-radix number of its
bins, the first feature the most significant (so the paper's five features give the indices
0..71 delibctl has always stored). The layout is a value: built from the settings by
:func:`layout_of`, compared by :meth:`ClassLayout.describe` (names, bins and what fixes them),
which is what a profile set records as the layout it was learnt under.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from delibctl.config import PerceptionConfig, WorldConfig
from delibctl.perception.features import ProblemFeature

# More classes than this and a profile set could never be learnt: each needs its own samples.
MAX_CLASSES = 100_000
# Between a class label's bin names (ClassLayout.label).
LABEL_SEPARATOR = "/"


@dataclass(frozen=True)
class ClassLayout:
    names: tuple[str, ...]
    features: tuple[ProblemFeature, ...]

    @cached_property
    def sizes(self) -> tuple[int, ...]:
        return tuple(len(f.values) for f in self.features)

    @property
    def count(self) -> int:
        return math.prod(self.sizes)

    def index(self, bins: tuple[int, ...]) -> int:
        i = 0
        for b, n in zip(bins, self.sizes):
            i = i * n + b
        return i

    def bins(self, index: int) -> tuple[int, ...]:
        if not 0 <= index < self.count:
            raise ValueError(f"problem class index must be in 0..{self.count - 1}, got {index}")
        out = []
        for n in reversed(self.sizes):
            index, b = divmod(index, n)
            out.append(b)
        return tuple(reversed(out))

    def problem_class(self, index: int) -> "ProblemClass":
        return ProblemClass(self, self.bins(index))

    def values(self, index: int) -> dict[str, str]:
        return {n: f.values[b] for n, f, b in zip(self.names, self.features, self.bins(index))}

    def label_parts(self, index: int) -> tuple[str, ...]:
        """A class's bin names, in the layout's order: its label's parts (a figure's columns)."""
        return tuple(f.values[b] for f, b in zip(self.features, self.bins(index)))

    def label(self, index: int) -> str:
        """A class's name wherever a user reads one (tables, figures, JSON): every feature's bin
        name, in the layout's order, joined by ``/``. The words are the bins' own, the ones
        ``profiles show --feature NAME=VALUE`` takes and docs/decisions.md defines; plain ASCII
        so it reads the same in any terminal, pipe, CSV or grep.

        >>> from delibctl.perception import PAPER_LAYOUT
        >>> PAPER_LAYOUT.label(PAPER_LAYOUT.index((2, 2, 1, 0, 1)))
        'far/fast/wall/no-object/towards'
        """
        return LABEL_SEPARATOR.join(self.label_parts(index))

    def describe(self) -> list[dict[str, Any]]:
        """The layout as JSON values: per feature its name, bins and settings (provenance)."""
        return [{"name": n, "values": list(f.values), **f.settings()} for n, f in zip(self.names, self.features)]


@dataclass(frozen=True, slots=True)
class ProblemClass:
    """One class of a layout: its bins, index and names. ``pc["speed"]`` is the speed bin."""

    layout: ClassLayout
    bins: tuple[int, ...]

    @property
    def index(self) -> int:
        return self.layout.index(self.bins)

    def __getitem__(self, feature: str) -> int:
        try:
            return self.bins[self.layout.names.index(feature)]
        except ValueError:
            raise KeyError(f"this layout has no feature {feature!r} ({', '.join(self.layout.names)})") from None

    @property
    def values(self) -> dict[str, str]:
        return self.layout.values(self.index)

    @property
    def label(self) -> str:
        return self.layout.label(self.index)


def layout_of(perception: PerceptionConfig, world: WorldConfig) -> ClassLayout:
    """The layout the settings name (``perception.features``), each feature built from them."""
    from delibctl.registry import FEATURES

    built = []
    for name in perception.features:
        cls = FEATURES.load(FEATURES.check(name, "perception.features"))
        feature = cls.build(perception, world)
        values = getattr(feature, "values", ())
        if len(values) < 2 or len(set(values)) != len(values):
            raise ValueError(f"feature {name!r}: needs at least two distinct bin names, has {list(values)}")
        built.append(feature)
    layout = ClassLayout(tuple(perception.features), tuple(built))
    if layout.count > MAX_CLASSES:
        raise ValueError(f"perception.features: {layout.count:,} problem classes (at most {MAX_CLASSES:,})")
    return layout


# The paper's layout (Figure 9): distance, speed, wall, object, direction, at the default bins;
# what a profile set recorded before layouts were recorded was learnt under.
PAPER_FEATURES = ("distance", "speed", "wall", "object", "direction")
PAPER_LAYOUT = layout_of(PerceptionConfig(features=PAPER_FEATURES), WorldConfig())


class _Recorded(ProblemFeature):
    """A feature known only from a recorded layout (for naming a stored set's classes)."""

    def __init__(self, values: tuple[str, ...]) -> None:
        self.values = values  # type: ignore[misc]  # per instance: each recorded feature has its own


def recorded_layout(description: list[dict[str, Any]] | tuple[dict[str, Any], ...] | None) -> ClassLayout:
    """A layout from its :meth:`ClassLayout.describe` (a profile set's provenance): enough to
    name and count classes, not to measure them. None (not recorded: a set imported from a
    file without provenance) is the paper's layout, the only one delibctl had before."""
    if description is None:
        return PAPER_LAYOUT
    names = tuple(f["name"] for f in description)
    return ClassLayout(names, tuple(_Recorded(tuple(f["values"])) for f in description))
