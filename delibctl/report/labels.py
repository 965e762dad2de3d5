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
    leader_from: float = 10.0,
) -> list[Box] | None:
    """A box per label, or None when some label has no place within ``reach`` pixels.

    Each box lies inside ``bounds`` and overlaps no ``hard`` box (the points) and no box
    placed before it. Labels are placed in the order given, each where it is nearest its
    point, counting each ``soft`` box (an error bar) it would cover as ``soft_cost`` pixels
    further: a label moves a little to clear a bar, but not across the plot. A label further
    than ``leader_from`` pixels from its point gets a leader line (the figure draws it): that
    line crosses no other label and no other leader, and no label is placed across one.

    >>> place_labels([(10, 10)], [(20, 8)], (0, 0, 100, 100), gap=2)
    [(12.0, 6.0, 32.0, 14.0)]
    """
    placed: list[Box] = []
    leaders: list[tuple[Point, Point]] = []
    for anchor, size in zip(anchors, sizes):
        box = _best_fit(anchor, size, bounds, [*hard, *placed], soft, gap, reach, soft_cost,
                        (placed, leaders, leader_from))
        if box is None:
            return None
        placed.append(box)
        end = nearest_point(box, anchor)
        if math.dist(end, anchor) > leader_from:
            leaders.append((anchor, end))
    return placed


def column_labels(anchors: Sequence[Point], sizes: Sequence[tuple[float, float]], bounds: Box, hard: Sequence[Box],
                  gap: float = 4.0) -> list[Box] | None:
    """Where points are heaped too closely for labels beside them: the labels in one column
    right of every ``hard`` box, in the points' top-to-bottom order (so that leader lines from
    the points to their labels keep to that order), centred on the points' mean height; None
    when the column does not fit in ``bounds``.

    >>> column_labels([(10, 20), (12, 10)], [(20, 8), (20, 8)], (0, 0, 100, 100), [(8, 8, 14, 22)])
    [(26.0, 17.0, 46.0, 25.0), (26.0, 5.0, 46.0, 13.0)]
    """
    if not anchors:
        return []
    left = max([b[2] for b in hard] + [a[0] for a in anchors]) + 3 * gap
    if left + max(w for w, _ in sizes) > bounds[2]:
        return None
    total = sum(h for _, h in sizes) + gap * (len(sizes) - 1)
    if total > bounds[3] - bounds[1]:
        return None
    middle = sum(a[1] for a in anchors) / len(anchors)
    top = min(max(middle + total / 2, bounds[1] + total), bounds[3])
    out: dict[int, Box] = {}
    # Top to bottom; on one level, right to left: so that no two leader lines cross there.
    for i in sorted(range(len(anchors)), key=lambda k: (-anchors[k][1], -anchors[k][0])):
        w, h = sizes[i]
        out[i] = (left, top - h, left + w, top)
        top -= h + gap
    return [out[i] for i in range(len(anchors))]


def nearest_point(box: Box, p: Point) -> Point:
    """The point of ``box`` nearest ``p`` (where a leader line from ``p`` meets the label)."""
    return (min(max(p[0], box[0]), box[2]), min(max(p[1], box[1]), box[3]))


def _side(p: Point, q: Point, r: Point) -> float:
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def segments_cross(a: tuple[Point, Point], b: tuple[Point, Point]) -> bool:
    """Whether two segments properly cross (touching at an end does not count)."""
    (p1, p2), (q1, q2) = a, b
    # Apart in x or y: no crossing (the trade-off asks this ~6,000 times a figure, mostly of far segments).
    if max(p1[0], p2[0]) < min(q1[0], q2[0]) or max(q1[0], q2[0]) < min(p1[0], p2[0]) \
            or max(p1[1], p2[1]) < min(q1[1], q2[1]) or max(q1[1], q2[1]) < min(p1[1], p2[1]):
        return False
    d1, d2 = _side(q1, q2, p1), _side(q1, q2, p2)
    d3, d4 = _side(p1, p2, q1), _side(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


def segment_hits_box(seg: tuple[Point, Point], box: Box) -> bool:
    """Whether a segment passes through a box's inside (an end inside counts)."""
    (x0, y0), (x1, y1) = seg
    # Wholly on one side of the box (touching it at most): neither inside it nor across an edge.
    if max(x0, x1) <= box[0] or min(x0, x1) >= box[2] or max(y0, y1) <= box[1] or min(y0, y1) >= box[3]:
        return False
    if any(box[0] < x < box[2] and box[1] < y < box[3] for x, y in seg):
        return True
    corners = ((box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3]))
    return any(segments_cross(seg, (corners[i], corners[(i + 1) % 4])) for i in range(4))


def _leader_clear(anchor: Point, box: Box, leaders_state: tuple[list[Box], list[tuple[Point, Point]], float]) -> bool:
    placed, leaders, leader_from = leaders_state
    if any(segment_hits_box(seg, box) for seg in leaders):
        return False
    end = nearest_point(box, anchor)
    if math.dist(end, anchor) <= leader_from:
        return True
    mine = (anchor, end)
    return not any(segment_hits_box(mine, b) for b in placed) and not any(segments_cross(mine, s) for s in leaders)


def _best_fit(anchor: Point, size: tuple[float, float], bounds: Box, blocked: list[Box], soft: Sequence[Box],
              gap: float, reach: float, soft_cost: float,
              leaders_state: tuple[list[Box], list[tuple[Point, Point]], float]) -> Box | None:
    best: tuple[float, Box] | None = None
    for k in range(max(1, math.ceil(reach / gap))):
        distance = gap * (k + 1)
        if best is not None and best[0] <= distance:
            break  # nothing further out can cost less
        for direction in DIRECTIONS:
            box = label_box(anchor, size, direction, distance)
            if not inside(box, bounds) or any(overlaps(box, b) for b in blocked):
                continue
            if not _leader_clear(anchor, box, leaders_state):
                continue
            cost = distance + soft_cost * sum(overlaps(box, s) for s in soft)
            if best is None or cost < best[0]:
                best = (cost, box)
    return None if best is None else best[1]
