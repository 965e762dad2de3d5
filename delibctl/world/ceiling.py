"""The reachability ceiling: the trials that no admissible goalie motion could touch.

A bound, not a goalie (docs/decisions.md, "The reachability ceiling"). Until the ball first
touches the goalie its path does not depend on the goalie, so the robot-free path decides it.
A goalie that starts at rest at its guard position ``g``, never exceeds ``robot_max_speed``
nor ``robot_max_acceleration`` and keeps its centre inside its box ``B`` can have its centre
``t`` seconds in anywhere in

    R(t) = B ∩ disc(g, D(t))

and nowhere else, ``D(t)`` being the farthest it can travel from rest (full acceleration, then
full speed, never braking): ``B`` is convex and holds ``g``, so the straight
accelerate-then-cruise motion to a point of ``R(t)`` stays in ``B``, and going slower it
arrives at exactly ``t``; no motion gets farther (the engine, stepping 1 ms at a time, gets a
little less far: only safer). So it can touch the ball at ``t`` if and only if the ball's
centre is then within the contact radius of ``R(t)``. If that holds at no instant before the
trial ends, no goalie of ours could have touched the ball: the trial is out of reach for every
selector, perfect prediction included. What the ceiling proves is one-sided: the trials it
calls out of reach are out of reach; of the others it says only that they are not proven out of
reach, not that a useful touch (one that keeps the ball out of the goal) was possible.

The path is known at its samples, a control tick apart. Between two of them the ball moves
along the straight segment joining them unless a contact turned it (:attr:`World.contacts`),
and ``R`` only grows with time, so each segment is tested, exactly, against the reach at its
*end* (which holds every earlier reach); a straight segment that passes is cut into one piece
per physics step, each tested against the reach at the latest instant the ball can be on it
(:func:`_pieces_in_reach`); an interval a contact may have bent gets a proven margin
(:func:`bend_margin`). Against an independent test of every physics step
(tests/test_science.py) it is never below, and above on at most 0.5% of trials.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain

import numpy as np

from delibctl.config import WorldConfig
from delibctl.world.field import contact_radius, goalie_box, guard_position

Vec = tuple[float, float]
Box = tuple[float, float, float, float]  # (x_lo, x_hi, y_lo, y_hi), as field.goalie_box

# Physics steps after a contact's last one in which the path may still bend: the ball's rolling
# joint is warm-started with the impulse of the step before, which after a bounce points the old
# way, and takes a step or two to realign with the new velocity (measured on 300 scenes: the
# 1 ms positions are on the segment to 2e-15 m from the second step after a contact on; one
# step more for safety).
SETTLE_STEPS = 3
# m added to a bent interval's path length: the engine's push-out of an overlap (about 0.6% of
# the overlap per step, under 0.1 mm) and the at most a*dt per step a misaligned rolling impulse
# can add to the speed while it settles (0.5 mm/s): both far below this.
PUSH_ALLOWANCE = 1e-3
# m of slack on every comparison, for floating-point rounding (the straight path's 1 ms
# positions lie on its segment to 1e-14 m).
EPS = 1e-6


def max_travel(t: float, vmax: float, amax: float) -> float:
    """The farthest a body at rest can be ``t`` s later with speed <= vmax, acceleration <= amax."""
    ramp = vmax / amax
    if t <= ramp:
        return 0.5 * amax * t * t
    return 0.5 * amax * ramp * ramp + vmax * (t - ramp)


def max_travels(t: np.ndarray, vmax: float, amax: float) -> np.ndarray:
    """:func:`max_travel` of every entry of ``t``."""
    ramp = vmax / amax
    return np.where(t <= ramp, 0.5 * amax * t * t, 0.5 * amax * ramp * ramp + vmax * (t - ramp))


def reachable(
    positions: Sequence[Vec],
    tick: float,
    w: WorldConfig,
    contacts: Sequence[tuple[int, int]] | None = None,
    end_time: float | None = None,
) -> bool:
    """Whether the ball at ``positions[i]`` (time ``i * tick``) is not proven out of reach.

    ``positions`` is the robot-free path up to the trial's end, its last entry the end, at
    ``end_time`` (a trial can end within a tick; without it, a tick after the entry before,
    which is only more generous). ``contacts`` are the (first, last) physics steps of the ball's
    contacts on this path (:attr:`World.contacts`); without them any interval may hold a bounce
    and every one gets the margin of :func:`bend_margin`: sound, but looser. False proves that
    no admissible goalie motion could touch the ball before the trial ended; True proves
    nothing (docs/decisions.md, "The reachability ceiling").
    """
    x, y = _coordinates(positions)
    ax, ay, bx, by = x[:-1], y[:-1], x[1:], y[1:]
    n = len(ax)
    start = tick * np.arange(n)
    span = np.full(n, tick)
    if end_time is not None:  # the last interval ends with the trial
        span[-1] = min(max(end_time - start[-1], 0.0), tick)
    reach = max_travels(start + span, w.robot_max_speed, w.robot_max_acceleration)
    box, guard = goalie_box(w), guard_position(w)
    # In passes, for speed; the answer is the last pass's. A sample whose nearest box point is
    # in reach at its own instant settles it (most reachable trials). Else each segment against
    # the reach at its end, exactly, on the intervals a cheap necessary condition leaves: none
    # within the margin proves the trial out of reach.
    if _sample_in_reach(bx, by, reach, contact_radius(w), box, guard):
        return True
    bent = _bent(n, tick, w, contacts)
    margin = contact_radius(w) + EPS + bend_margin(np.hypot(bx - ax, by - ay), bent, span, w)
    near = np.flatnonzero(_near(ax, ay, bx, by, reach, margin, box, guard))
    gap = _segment_distance(ax[near], ay[near], bx[near], by[near], reach[near], box, guard)
    hit = near[gap <= margin[near]]
    if hit.size == 0:
        return False
    if bent[hit].any():
        return True  # a bent interval has no finer test
    # Straight intervals only: the reach at the interval's end was generous for most of it.
    pieces = int(round(tick / w.dt))
    return _pieces_in_reach(ax[hit], ay[hit], bx[hit], by[hit], start[hit], span[hit], pieces, margin[hit], w)


def _pieces_in_reach(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, start: np.ndarray,
                     span: np.ndarray, pieces: int, margin: np.ndarray, w: WorldConfig) -> bool:
    """The segment test with each straight segment cut into ``pieces`` equal pieces (one per
    physics step), piece ``k`` (of 1 .. pieces) against the reach at ``k / pieces`` of its
    interval.

    On a straight interval the ball only slows (rolling resistance, nothing else), so the
    distance it has covered is concave in time: by ``k / pieces`` of the interval it is at least
    ``k / pieces`` of the way along. So any instant at which it is on piece ``k`` (at most
    ``k / pieces`` of the way) comes no later than ``k / pieces`` of the interval.
    """
    k = np.arange(1, pieces + 1) / pieces
    f0, f1 = (k - 1 / pieces)[None, :], k[None, :]
    dx, dy = (bx - ax)[:, None], (by - ay)[:, None]
    px, py = ax[:, None] + f0 * dx, ay[:, None] + f0 * dy
    qx, qy = ax[:, None] + f1 * dx, ay[:, None] + f1 * dy
    reach = max_travels(start[:, None] + f1 * span[:, None], w.robot_max_speed, w.robot_max_acceleration)
    gap = _segment_distance(px.ravel(), py.ravel(), qx.ravel(), qy.ravel(), reach.ravel(), goalie_box(w),
                            guard_position(w))
    return bool((gap <= np.repeat(margin, pieces)).any())


def _coordinates(positions: Sequence[Vec]) -> tuple[np.ndarray, np.ndarray]:
    """x and y of the path as arrays, at least two samples (one instant: the ball at rest)."""
    flat = np.fromiter(chain.from_iterable(positions), dtype=float, count=2 * len(positions))
    x, y = flat[0::2], flat[1::2]
    if len(x) == 1:
        x, y = np.repeat(x, 2), np.repeat(y, 2)
    return x, y


def _bent(n: int, tick: float, w: WorldConfig, contacts: Sequence[tuple[int, int]] | None) -> np.ndarray:
    """Which of the ``n`` intervals between samples a contact may have bent the path in.

    Interval ``i`` holds physics steps ``i * k .. i * k + k - 1`` (``k`` steps a tick): the
    position after step ``s`` is the ball at ``(s + 1) * dt``. A contact from step ``first`` to
    ``last`` turns the ball on those steps and the next :data:`SETTLE_STEPS`."""
    if contacts is None:
        return np.ones(n, dtype=bool)
    k = int(round(tick / w.dt))
    change = np.zeros(n + 1, dtype=int)
    for first, last in contacts:
        lo, hi = first // k, (last + SETTLE_STEPS) // k + 1
        if lo < n:
            change[lo] += 1
            change[min(hi, n)] -= 1
    return np.cumsum(change[:-1]) > 0


def bend_margin(displacement: np.ndarray, bent: np.ndarray, span: np.ndarray, w: WorldConfig) -> np.ndarray:
    """How far from the segment between its samples the ball can be within each interval
    (``span``: its length in s).

    Zero where the path is straight. Where it may be bent: a path of length at most ``L`` from
    ``p`` to ``q`` (``|q - p| = d``) stays in the ellipse with foci ``p``, ``q`` and major
    axis ``L``, which lies within ``sqrt(L^2 - d^2) / 2`` (its half minor axis) of the segment.
    ``L`` is the interval at the speed the ball cannot then exceed: the ball only slows (rolling
    resistance; bounces with restitution below 1), so it is no faster than the kick's greatest
    speed, nor than its mean speed over any straight interval before (in which it was at no
    point slower than at any later time); plus :data:`PUSH_ALLOWANCE`.
    """
    speed = displacement / np.where(span > 0, span, np.inf)
    # Only full intervals bound a later one's speed (the last, which may be shorter, bounds none).
    straight = np.where(bent, np.inf, speed)
    earlier = np.minimum.accumulate(np.concatenate([[w.speed_max], straight[:-1]]))
    length = earlier * span + PUSH_ALLOWANCE
    slack = np.sqrt(np.maximum(length * length - displacement * displacement, 0.0)) / 2
    return np.where(bent, slack, 0.0)


def _sample_in_reach(x: np.ndarray, y: np.ndarray, reach: np.ndarray, contact: float, box: Box,
                     guard: Vec) -> bool:
    """A sufficient condition: some interval's end sample has its nearest box point within
    reach (that point is in ``R``) and within the contact radius of the sample (a touch there
    and then was possible)."""
    x_lo, x_hi, y_lo, y_hi = box
    qx, qy = np.minimum(np.maximum(x, x_lo), x_hi), np.minimum(np.maximum(y, y_lo), y_hi)
    hit = (np.hypot(x - qx, y - qy) <= contact) & (np.hypot(qx - guard[0], qy - guard[1]) <= reach)
    return bool(hit.any())


def _near(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, reach: np.ndarray,
          margin: np.ndarray, box: Box, guard: Vec) -> np.ndarray:
    """A cheap necessary condition: the intervals whose segment comes within ``margin`` of the
    box's far edge (``y_hi``) or nearer the goal, and of the reach disc (as it must, to come
    that near ``R``)."""
    gx, gy = guard
    close_to_box = np.minimum(ay, by) <= box[3] + margin
    close_to_disc = _point_to_segment(gx, gy, ax, ay, bx, by) <= reach + margin
    return close_to_box & close_to_disc


def segment_distance(a: np.ndarray, b: np.ndarray, radius: np.ndarray, box: Box, centre: Vec) -> np.ndarray:
    """The distance from each segment ``[a[i], b[i]]`` (rows of ``a``, ``b``) to
    ``box ∩ disc(centre, radius[i])``, exactly.

    The set ``K`` is convex and holds ``centre`` (inside the box). If a segment meets ``K`` the
    distance is 0; if not, the nearest pair of points is a segment end and a point of ``K``'s
    boundary (the box's edges clipped to the disc, and the arc of the circle inside the box),
    or a vertex of ``K`` (an end of a clipped edge) and a point of the segment, or a point
    inside the segment and one inside an arc: then the pair is radial, so the segment's point
    is its nearest to ``centre``. Every candidate is a true distance between the two sets, so
    the least one is the distance.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return _segment_distance(a[:, 0], a[:, 1], b[:, 0], b[:, 1], np.asarray(radius, dtype=float), box, centre)


def _segment_distance(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, radius: np.ndarray,
                      box: Box, centre: Vec) -> np.ndarray:
    """:func:`segment_distance` on coordinate arrays."""
    gx, gy = centre
    best = np.full(len(ax), np.inf)
    for e1x, e1y, e2x, e2y, valid in _clipped_edges(radius, box, centre):
        # Two segments that do not cross: their distance is an end of one to the other.
        ends = (_point_to_segment(ax, ay, e1x, e1y, e2x, e2y), _point_to_segment(bx, by, e1x, e1y, e2x, e2y),
                _point_to_segment(e1x, e1y, ax, ay, bx, by), _point_to_segment(e2x, e2y, ax, ay, bx, by))
        nearest = np.minimum(np.minimum(ends[0], ends[1]), np.minimum(ends[2], ends[3]))
        best = np.where(valid, np.minimum(best, nearest), best)
    fx, fy = _foot(gx, gy, ax, ay, bx, by)
    for px, py in ((ax, ay), (bx, by), (fx, fy)):
        best = np.minimum(best, _to_arc(px, py, radius, box, centre))
    return np.where(_meets(ax, ay, bx, by, radius, box, centre), 0.0, best)


def _meets(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, radius: np.ndarray, box: Box,
           centre: Vec) -> np.ndarray:
    """Whether each segment meets ``box ∩ disc``: its part inside the box (Liang-Barsky clip)
    comes within ``radius`` of the centre."""
    x_lo, x_hi, y_lo, y_hi = box
    s0, s1 = np.zeros(len(ax)), np.ones(len(ax))
    for start, end, lo, hi in ((ax, bx, x_lo, x_hi), (ay, by, y_lo, y_hi)):
        step = end - start
        with np.errstate(divide="ignore", invalid="ignore"):
            t_lo, t_hi = (lo - start) / step, (hi - start) / step
        flat = step == 0.0  # parallel to these edges: inside for all of it, or for none
        inside = (start >= lo) & (start <= hi)
        enter = np.where(flat, np.where(inside, 0.0, np.inf), np.minimum(t_lo, t_hi))
        leave = np.where(flat, np.where(inside, 1.0, -np.inf), np.maximum(t_lo, t_hi))
        s0, s1 = np.maximum(s0, enter), np.minimum(s1, leave)
    clipped = s0 <= s1
    s0, s1 = np.where(clipped, s0, 0.0), np.where(clipped, s1, 0.0)
    dx, dy = bx - ax, by - ay
    near = _point_to_segment(centre[0], centre[1], ax + s0 * dx, ay + s0 * dy, ax + s1 * dx, ay + s1 * dy)
    return clipped & (near <= radius)


Edge = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _clipped_edges(radius: np.ndarray, box: Box, centre: Vec) -> list[Edge]:
    """Each box edge's part inside the disc: (x, y of one end, x, y of the other, not empty)."""
    x_lo, x_hi, y_lo, y_hi = box
    gx, gy = centre
    edges: list[Edge] = []
    # (the edge's fixed coordinate, whether that is y, the range of the other coordinate)
    for fixed, horizontal, lo, hi in ((y_lo, True, x_lo, x_hi), (y_hi, True, x_lo, x_hi),
                                      (x_lo, False, y_lo, y_hi), (x_hi, False, y_lo, y_hi)):
        offset = fixed - (gy if horizontal else gx)
        half = np.sqrt(np.maximum(radius * radius - offset * offset, 0.0))
        along = gx if horizontal else gy
        first, last = np.maximum(lo, along - half), np.minimum(hi, along + half)
        valid = (abs(offset) <= radius) & (first <= last)
        const = np.full(len(radius), fixed)
        edges.append((first, const, last, const, valid) if horizontal else (const, first, const, last, valid))
    return edges


def _to_arc(px: np.ndarray, py: np.ndarray, radius: np.ndarray, box: Box, centre: Vec) -> np.ndarray:
    """The distance from ``p`` to the circle's nearest point (radially out from the centre) if
    that point is in the box, else inf (that part of the circle bounds no part of the set)."""
    x_lo, x_hi, y_lo, y_hi = box
    gx, gy = centre
    ox, oy = px - gx, py - gy
    r = np.hypot(ox, oy)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = radius / r
    kx, ky = gx + ox * scale, gy + oy * scale
    inside = (r > 0) & (kx >= x_lo) & (kx <= x_hi) & (ky >= y_lo) & (ky <= y_hi)
    return np.where(inside, np.abs(r - radius), np.inf)


Coordinate = np.ndarray | float


def _foot(px: Coordinate, py: Coordinate, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray,
          by: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point of each segment ``[a, b]`` nearest to ``p`` (one point, or one per segment)."""
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        s = ((px - ax) * dx + (py - ay) * dy) / length2
    s = np.clip(np.where(length2 > 0, s, 0.0), 0.0, 1.0)
    return ax + s * dx, ay + s * dy


def _point_to_segment(px: Coordinate, py: Coordinate, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray,
                      by: np.ndarray) -> np.ndarray:
    """The distance from ``p`` (one point, or one per segment) to each segment ``[a, b]``."""
    fx, fy = _foot(px, py, ax, ay, bx, by)
    return np.hypot(px - fx, py - fy)
