"""Where a figure's point labels go: beside their points, clear of every other label, point
and (where room allows) error bar, and inside the axes. Pure geometry on pixel boxes; the
figures measure their texts with matplotlib's renderer and hand the sizes in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Box = tuple[float, float, float, float]  # (x0, y0, x1, y1) in pixels, x0 <= x1 and y0 <= y1
Point = tuple[float, float]

# Directions tried at each distance, in order of preference: beside the point first (text
# reads rightwards), then above and below, then the diagonals.
DIRECTIONS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


def overlaps(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def inside(a: Box, bounds: Box) -> bool:
    return bounds[0] <= a[0] and bounds[1] <= a[1] and a[2] <= bounds[2] and a[3] <= bounds[3]


def label_box(anchor: Point, size: tuple[float, float], direction: tuple[int, int], distance: float) -> Box:
    """The box of a ``size`` (width, height) label placed ``distance`` pixels from ``anchor``
    in ``direction``: its near edge (or corner) that far from the point."""
    (x, y), (w, h), (dx, dy) = anchor, size, direction
    cx = x + dx * (distance + w / 2)
    cy = y + dy * (distance + h / 2)
    return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


def place_labels(
    anchors: Sequence[Point],
    sizes: Sequence[tuple[float, float]],
    bounds: Box,
    hard: Sequence[Box] = (),
    soft: Sequence[Box] = (),
    gap: float = 4.0,
    reach: float = 80.0,
    soft_cost: float = 10.0,
) -> list[Box] | None:
    """A box per label, or None when some label has no place within ``reach`` pixels.

    Each box lies inside ``bounds`` and overlaps no ``hard`` box (the points) and no box
    placed before it. Labels are placed in the order given, each where it is nearest its
    point, counting each ``soft`` box (an error bar) it would cover as ``soft_cost`` pixels
    further: a label moves a little to clear a bar, but not across the plot.

    >>> place_labels([(10, 10)], [(20, 8)], (0, 0, 100, 100), gap=2)
    [(12.0, 6.0, 32.0, 14.0)]
    """
    placed: list[Box] = []
    for anchor, size in zip(anchors, sizes):
        box = _best_fit(anchor, size, bounds, [*hard, *placed], soft, gap, reach, soft_cost)
        if box is None:
            return None
        placed.append(box)
    return placed


def _best_fit(anchor: Point, size: tuple[float, float], bounds: Box, blocked: list[Box], soft: Sequence[Box],
              gap: float, reach: float, soft_cost: float) -> Box | None:
    best: tuple[float, Box] | None = None
    for k in range(max(1, math.ceil(reach / gap))):
        distance = gap * (k + 1)
        if best is not None and best[0] <= distance:
            break  # nothing further out can cost less
        for direction in DIRECTIONS:
            box = label_box(anchor, size, direction, distance)
            if not inside(box, bounds) or any(overlaps(box, b) for b in blocked):
                continue
            cost = distance + soft_cost * sum(overlaps(box, s) for s in soft)
            if best is None or cost < best[0]:
                best = (cost, box)
    return None if best is None else best[1]
