"""What a profile set was learnt under: the class layout, the predictors' knowledge, alpha.

Q(C, d, t) means something only under the layout that defines C (features, bins and what fixes
them), for the predictors d as their knowledge made them, averaged with the recency weight
alpha. A set records these (the first run that learns into it, or the file it was imported
from); using the set under a different layout is refused, and so is learning into it with
other knowledge or another alpha (the average would mix two things). A field not recorded
(None: a set imported from a file without provenance) is accepted, and a learning run records
it. Pure values and comparisons; the store keeps them (store.profilesets).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class Provenance:
    layout: tuple[dict[str, Any], ...] | None = None  # ClassLayout.describe()
    knowledge: str | None = None  # sha256 of the knowledge base's JSON
    alpha: float | None = None

    @staticmethod
    def of(layout: list[dict[str, Any]] | None, knowledge: str | None, alpha: float | None) -> "Provenance":
        return Provenance(tuple(layout) if layout is not None else None, knowledge, alpha)

    def layout_json(self) -> str | None:
        return None if self.layout is None else json.dumps(list(self.layout), sort_keys=True)

    @staticmethod
    def parse_layout(text: str | None) -> tuple[dict[str, Any], ...] | None:
        if text is None:
            return None
        value = json.loads(text)
        if not isinstance(value, list) or not all(isinstance(f, dict) and "name" in f and "values" in f for f in value):
            raise ValueError("a class layout is a list of {name, values, ...} features")
        return tuple(value)

    def to_dict(self) -> dict[str, Any]:
        return {"class_layout": None if self.layout is None else list(self.layout),
                "knowledge_digest": self.knowledge, "alpha": self.alpha}

    @staticmethod
    def from_dict(data: dict[str, Any] | None) -> "Provenance":
        if not data:
            return Provenance()
        layout = data.get("class_layout")
        alpha = data.get("alpha")
        if alpha is not None and (isinstance(alpha, bool) or not isinstance(alpha, (int, float))):
            raise ValueError(f"provenance: alpha must be a number, got {alpha!r}")
        knowledge = data.get("knowledge_digest")
        if knowledge is not None and not isinstance(knowledge, str):
            raise ValueError(f"provenance: knowledge_digest must be a string, got {knowledge!r}")
        return Provenance(Provenance.parse_layout(json.dumps(layout)) if layout is not None else None,
                          knowledge, None if alpha is None else float(alpha))

    def filled(self, other: "Provenance") -> "Provenance":
        """This provenance with its unrecorded fields taken from ``other``."""
        return Provenance(self.layout if self.layout is not None else other.layout,
                          self.knowledge if self.knowledge is not None else other.knowledge,
                          self.alpha if self.alpha is not None else other.alpha)


def difference(stored: Provenance, wanted: Provenance, *, learning: bool) -> str | None:
    """Why a set recorded as ``stored`` cannot be used as ``wanted`` (None: it can).

    The layout must agree for any use; knowledge and alpha only for learning into the set.
    """
    if stored.layout is not None and wanted.layout is not None:
        said = _layout_difference(stored.layout, wanted.layout)
        if said:
            return f"learnt under another class layout: {said}"
    if not learning:
        return None
    if stored.knowledge is not None and wanted.knowledge is not None and stored.knowledge != wanted.knowledge:
        return (f"learnt with other predictor knowledge ({stored.knowledge[:12]} there, {wanted.knowledge[:12]} here: "
                "the world, processes or knowledge settings differ)")
    if stored.alpha is not None and wanted.alpha is not None and not math.isclose(stored.alpha, wanted.alpha,
                                                                                   rel_tol=0, abs_tol=1e-12):
        return f"learnt with learning.alpha = {stored.alpha:g} (here {wanted.alpha:g})"
    return None


def _layout_difference(there: tuple[dict[str, Any], ...], here: tuple[dict[str, Any], ...]) -> str | None:
    names_there, names_here = [f["name"] for f in there], [f["name"] for f in here]
    if names_there != names_here:
        return f"features {', '.join(names_there)} there, {', '.join(names_here)} here"
    for a, b in zip(there, here):
        for key in sorted(set(a) | set(b)):
            if key != "name" and a.get(key) != b.get(key):
                return f"feature {a['name']!r}: {key} {_show(a.get(key))} there, {_show(b.get(key))} here"
    return None


def _show(value: Any) -> str:
    return "(none)" if value is None else json.dumps(value)
