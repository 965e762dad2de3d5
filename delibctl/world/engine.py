"""A faster ``Space.step`` and body getters for the World, through pymunk's private parts.

What it patches, and why. The World's trials are nearly all physics steps and control ticks
(docs/performance.md), and pymunk's Python costs more there than the engine's C:

* pymunk's ``Space.step`` checks newly added bodies' masses, locks the space so that callbacks
  defer adds and removes, calls the engine's ``cpSpaceStep``, then does the adds, removes and
  post-step callbacks queued during the step: about two thirds of a step's time on this field
  (cProfile). :func:`engine_step` and :func:`engine_steps` call ``cpSpaceStep`` themselves inside
  the same lock, and hand a step to pymunk's own whenever something is queued, so the engine
  computes the same world, bit for bit (tests/test_world.py holds them to pymunk's step).
* ``Body.position`` and ``Body.velocity`` build a ``Vec2d`` per read, a third of the cost of a
  control tick's reads: :func:`position`, :func:`velocity` and :func:`set_velocity` are the
  engine's getter and setter, taking :func:`handle` of the body and giving the struct's two
  floats (``.x``, ``.y``).

What it relies on, all of pymunk 7: its cffi library ``pymunk._chipmunk.lib`` (``cpSpaceStep``,
``cpSpaceGetTimestamp``, ``cpBodyGetPosition``, ``cpBodyGetVelocity``, ``cpBodySetVelocity``),
``Space._space`` and ``Body._body`` (the engine's pointers), the space's lock ``_locked`` and its
queues ``_bodies_to_check``, ``_add_later``, ``_remove_later``, ``_post_step_callbacks`` and
``_removed_shapes``.

The fallback, for another pymunk: without the library, :data:`lib` is None and every name here
is pymunk's public API (``handle`` is the body itself, ``position`` its property,
:func:`step_index` None so that the World counts its steps, :func:`engine_step` the space's own
``step``); a pymunk with the library but not the space's attributes steps with ``space.step``.
The trials come out the same either way, only slower (tests/test_world.py runs one without the
library).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sized
from typing import Any, Protocol

import pymunk

Vec = tuple[float, float]

try:  # the engine's own functions, which pymunk's properties and Space.step call
    from pymunk._chipmunk import lib as _chipmunk  # type: ignore[import-not-found]
except ImportError:  # another pymunk: its Python API throughout
    _chipmunk = None

lib: Any = _chipmunk
"""pymunk's cffi library of engine functions, or None when this pymunk has none to reach."""


class XY(Protocol):
    """A 2-vector as the getters give it: the engine's struct, or pymunk's ``Vec2d``."""

    @property
    def x(self) -> float: ...

    @property
    def y(self) -> float: ...


class Substepped(Protocol):
    """Whoever's collision callbacks count steps: told the running step's index within an
    :func:`engine_steps` call where the engine's step stamp is not read (:func:`step_index`)."""

    _substep: int


def _the_body(body: pymunk.Body) -> Any:
    return body


def _body_position(body: Any) -> XY:
    return body.position  # type: ignore[no-any-return]


def _body_velocity(body: Any) -> XY:
    return body.velocity  # type: ignore[no-any-return]


def _set_body_velocity(body: Any, velocity: Vec) -> None:
    body.velocity = velocity


def _engine_body(body: pymunk.Body) -> Any:
    return body._body


# A body's position and velocity as the step loops read them, per control tick: ``f(handle(body))``.
handle: Callable[[pymunk.Body], Any]
position: Callable[[Any], XY]
velocity: Callable[[Any], XY]
set_velocity: Callable[[Any, Vec], None]
if lib is not None:
    handle, position, velocity, set_velocity = (
        _engine_body, lib.cpBodyGetPosition, lib.cpBodyGetVelocity, lib.cpBodySetVelocity)
else:
    handle, position, velocity, set_velocity = _the_body, _body_position, _body_velocity, _set_body_velocity


def step_index(space: pymunk.Space, done: int = 0) -> Callable[[], int] | None:
    """``index()``: the index of the step running now, counting from the space's next step as
    ``done`` (the steps a world has run: a copy of a space counts on from its original's).

    The engine counts its steps (its timestamp, raised at the start of each), so a step loop
    need not write the index down at every step for the collision callbacks to read. None
    without the engine's functions: the caller counts (see :class:`Substepped`).
    """
    if lib is None:
        return None
    try:
        stamp, pointer = lib.cpSpaceGetTimestamp, space._space
    except AttributeError:
        return None
    first = stamp(pointer) + 1 - done  # the stamp during the step numbered 0
    return lambda: stamp(pointer) - first  # type: ignore[no-any-return]


def _queues(space: pymunk.Space) -> tuple[Sized, ...]:
    """What a collision callback can leave queued in ``space`` for after the step."""
    return (space._add_later, space._remove_later, space._post_step_callbacks, space._removed_shapes)


def guarded(
    space: pymunk.Space, queued: list[bool], handler: Callable[[pymunk.Arbiter, pymunk.Space, Any], None]
) -> Callable[[pymunk.Arbiter, pymunk.Space, Any], None]:
    """``handler``, appending to ``queued`` when it leaves an add, remove or post-step callback
    queued in ``space``: how :func:`engine_steps` knows to pause for pymunk's after-step work
    while testing one list between steps instead of four queues. Every collision callback of a
    space stepped by :func:`engine_steps` must be guarded (they are the only Python that runs
    inside a step). Without the space's queues the handler as it is: pymunk's step does it all.
    """
    try:
        queues = _queues(space)
    except AttributeError:
        return handler

    def call(arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        handler(arbiter, space, data)
        if any(queues):
            queued.append(True)

    return call


def engine_step(space: pymunk.Space) -> Callable[[float], None]:
    """``step(dt)``: ``space.step`` without pymunk's Python around the engine's own step, where that
    Python has nothing to do; the same C call, so the same world, bit for bit.

    The World queues nothing (its callbacks only record events), so each step here is the
    engine's call inside the same lock; any time something is queued (the first step after
    bodies were added; anything a callback queues) it is pymunk's full step. ``space.step``
    itself if this pymunk lacks what is relied on, or the space steps threaded (pymunk then
    calls another engine function).
    """
    if lib is None or getattr(space, "threaded", False):
        return space.step
    try:
        c_step, pointer = lib.cpSpaceStep, space._space
        checks, adds, removes, posts = (space._bodies_to_check, space._add_later, space._remove_later,
                                        space._post_step_callbacks)
        removed = space._removed_shapes
        space._locked  # noqa: B018  (the lock this relies on)
    except AttributeError:  # another pymunk: its own step, as ever
        return space.step
    full = space.step

    def step(dt: float) -> None:
        if checks or adds or removes or posts or removed:
            full(dt)
            return
        space._locked = True
        try:
            c_step(pointer, dt)
        finally:
            space._locked = False
        if adds or removes or posts or removed:  # queued by a callback during the step
            after_step(space)

    return step


def engine_steps(space: pymunk.Space, owner: Substepped, queued: list[bool]) -> Callable[[int, float, list[str]], int]:
    """``run(n, dt, ended)``: up to ``n`` steps as :func:`engine_step` takes them, stopping after
    the step at which ``ended`` (the world's list of trial ends) becomes non-empty; returns the
    steps run. In one call because a Python call per step, and the lock set and cleared around
    each, cost a third of the engine's own step: the lock is held across the steps instead.

    Between steps only two lists are tested: ``ended``, and ``queued``, to which the space's
    collision callbacks, :func:`guarded`, append when they leave an add, remove or post-step
    callback queued; the steps then pause for pymunk's after-step work, as its own step would do
    it. Without the engine's call (another pymunk) every step is pymunk's, one call each, and
    ``owner._substep`` gives the step's index in the call.
    """
    step = engine_step(space)
    if step == space.step:  # another pymunk: its own step, one call each
        def slow(n: int, dt: float, ended: list[str]) -> int:
            for i in range(n):
                owner._substep = i
                step(dt)
                if ended:
                    return i + 1
            return n

        return slow
    c_step, pointer = lib.cpSpaceStep, space._space
    checks, adds, removes, posts = (space._bodies_to_check, space._add_later, space._remove_later,
                                    space._post_step_callbacks)
    removed = space._removed_shapes

    def run(n: int, dt: float, ended: list[str]) -> int:
        i = 0
        while i < n:
            if checks or adds or removes or posts or removed:  # pymunk's full step for this one
                step(dt)
                i += 1
                queued.clear()  # what it queued, it has done
            else:
                space._locked = True
                try:
                    first = i + 1
                    for i in range(first, n + 1):  # i: the steps done once this one is
                        c_step(pointer, dt)
                        if ended or queued:
                            break
                finally:
                    space._locked = False
                if queued:  # a callback queued something during the last step
                    queued.clear()
                    after_step(space)
            if ended:
                return i
        return n

    return run


def after_step(space: pymunk.Space) -> None:
    """What pymunk's step does after the engine's: the adds, removes and post-step callbacks
    queued during it, in its order."""
    space._removed_shapes.clear()
    space.add(*space._add_later)
    space._add_later.clear()
    done = set()
    while space._remove_later:
        item, _ = space._remove_later.popitem()
        if item not in done:
            done.add(item)
            space._remove(item)
    for key in space._post_step_callbacks:
        space._post_step_callbacks[key](space)
    space._post_step_callbacks.clear()




class State:
    """What :func:`restore` gives a space built the same way as the one :func:`capture` read, at
    a moment when the engine holds no contact: its step stamp and last time step, one body's
    motion (what pymunk's own pickling of a Body keeps) and the accumulated impulse of one pivot
    joint on it (which warm-starts the joint's next step; pymunk's pickling drops it)."""

    __slots__ = ("impulse", "motion", "stamp", "time_step")

    def __init__(self, stamp: int, time_step: float, motion: tuple[Any, ...], impulse: Vec) -> None:
        self.stamp, self.time_step, self.motion, self.impulse = stamp, time_step, motion, impulse


_MOTION = ("force", "angle", "position", "velocity", "angular_velocity", "torque")  # pymunk's pickled Body state


def _impulse_slot() -> int | None:
    """Where a pivot joint's accumulated impulse (``jAcc``, a cpVect) lies in the engine's struct,
    in doubles from its start: found, not assumed, on a probe joint (its anchors, then the
    impulse 12 doubles on, as the engine lays out anchors, arms and mass matrix before it,
    checked against the joint's ``impulse``, the vector's length). None if not found."""
    if lib is None:
        return None
    try:
        from pymunk._chipmunk import ffi  # type: ignore[import-not-found]

        space = pymunk.Space()
        body = pymunk.Body(1.0, math.inf)
        body.velocity = (3.0, -4.0)
        anchors = ((0.125, -0.375), (0.0625, 0.8125))
        joint = pymunk.PivotJoint(space.static_body, body, *anchors)
        joint.max_bias, joint.max_force = 0.0, 0.5
        space.add(body, joint)
        space.step(0.01)
        words = ffi.cast("double *", joint._constraint)
        want = [*anchors[0], *anchors[1]]
        for i in range(64):
            if [words[i + k] for k in range(4)] == want:
                j = i + 12
                x, y = words[j], words[j + 1]
                return j if joint.impulse > 0 and math.hypot(x, y) == joint.impulse else None
    except Exception:  # noqa: BLE001  (any surprise here: do without)
        return None
    return None


_SLOT: list[int | None] = []


def _words(joint: pymunk.Constraint) -> tuple[Any, int] | None:
    if not _SLOT:
        _SLOT.append(_impulse_slot())
    slot = _SLOT[0]
    if slot is None:
        return None
    from pymunk._chipmunk import ffi

    return ffi.cast("double *", joint._constraint), slot


def capture(space: pymunk.Space, body: pymunk.Body, joint: pymunk.PivotJoint) -> State | None:
    """``space``'s state, ``body``'s motion and ``joint``'s accumulated impulse now
    (:class:`State`), or None: while the engine caches a contact (a collision under way, or
    ended less than its persistence ago), whose impulses warm-start the next steps and are not
    carried over (pymunk's own ``Space.copy`` does not carry them exactly either: its copies
    taken then part from the original within steps, docs/decisions.md), or where this pymunk
    lacks what it relies on (the library, ``Space._get_arbiters``, the joint's impulse found
    by :func:`_impulse_slot`). The caller then does without."""
    try:
        if space._get_arbiters():
            return None
        stamp, time_step = lib.cpSpaceGetTimestamp(space._space), lib.cpSpaceGetCurrentTimeStep(space._space)
    except AttributeError:
        return None
    words = _words(joint)
    if words is None:
        return None
    w, j = words
    return State(stamp, time_step, tuple(getattr(body, a) for a in _MOTION), (w[j], w[j + 1]))


def restore(space: pymunk.Space, body: pymunk.Body, joint: pymunk.PivotJoint, state: State) -> None:
    """Give ``space`` (built as the captured one was, without its other moving bodies, not yet
    stepped), ``body`` and ``joint`` the :class:`State`."""
    for a, value in zip(_MOTION, state.motion):
        setattr(body, a, value)
    lib.cpSpaceSetTimestamp(space._space, state.stamp)
    lib.cpSpaceSetCurrentTimeStep(space._space, state.time_step)
    words = _words(joint)
    assert words is not None  # a State was captured, so the slot was found
    w, j = words
    w[j], w[j + 1] = state.impulse
