"""The goalie world in pymunk 7 (paper section IV, Figure 5).

What runs per physics step is only ``space.step``: rolling resistance and the goalie's
acceleration limit are constraints solved inside the engine (pymunk's "top-down friction"
pivot joints), trial ends are collision callbacks, and the sequencing layer acts at the coarser
``control_period``. Nothing is recorded per step unless a trajectory is asked for. The engine is
stepped, and the bodies read, through world/engine.py's faster calls (the same world, bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pymunk

from delibctl.config import WorldConfig
from delibctl.world import engine
from delibctl.world.field import Scenario, goal_rect, guard_position

Vec = tuple[float, float]

# Collision categories (bit masks) and collision types.
WALL, PLAYER, ROBOT, BALL, GOAL = 1, 2, 4, 8, 16
KIND = {WALL: "wall", PLAYER: "player", ROBOT: "robot", GOAL: "goal"}
# What a ball-path ray cast may meet: the goalie is not an obstacle to its own predictions.
OBSTACLES = WALL | PLAYER | GOAL

OUTCOMES = ("intercepted", "goal", "stopped", "timeout")

_FILTERS: dict[tuple[int, int], pymunk.ShapeFilter] = {}


def _filter(category: int, mask: int) -> pymunk.ShapeFilter:
    """Shape filters are immutable values: one per (category, mask) for the process."""
    f = _FILTERS.get((category, mask))
    if f is None:
        f = _FILTERS[(category, mask)] = pymunk.ShapeFilter(categories=category, mask=mask)
    return f


def squared_speed_bound(stop: float) -> float:
    """The bound ``b`` with ``s < b`` exactly when ``math.sqrt(s) < stop``, for every squared
    speed ``s`` (a float >= 0, inf or nan): the least float whose square root reaches ``stop``.

    Exact, not approximate: the square root is correctly rounded, hence non-decreasing, so the
    squares whose root is below ``stop`` are all the floats below one bound. ``stop * stop`` is
    often one float off it (0.01 m/s: 1e-4 against 9.999999999999999e-05), so it is found by
    stepping from there. It saves the end rule a ``sqrt`` call per control tick.
    """
    if not stop > 0.0:  # no speed's root is below it (nan or not positive): nothing is below 0.0
        return 0.0
    bound = stop * stop
    if math.sqrt(bound) >= stop:
        while bound > 0.0 and math.sqrt(below := math.nextafter(bound, 0.0)) >= stop:
            bound = below
    else:
        while math.sqrt(bound) < stop:
            bound = math.nextafter(bound, math.inf)
    return bound


@dataclass(frozen=True, slots=True)
class Observation:
    """What the goalie perceives at one instant (exact state: the paper models no sensor noise)."""

    t: float
    ball_position: Vec
    ball_velocity: Vec
    robot_position: Vec
    robot_velocity: Vec


@dataclass(frozen=True, slots=True)
class CollisionEvent:
    """One ball collision: what it hit, the contact normal (out of the obstacle), velocities."""

    step: int
    kind: str
    normal: Vec
    velocity_before: Vec
    velocity_after: Vec

    def __reduce__(self) -> tuple[type, tuple]:  # type: ignore[type-arg]
        # Constructor arguments: cheaper to pickle than the dataclass default (docs/performance.md).
        return (CollisionEvent, (self.step, self.kind, self.normal, self.velocity_before, self.velocity_after))


@dataclass(frozen=True, slots=True)
class Snapshot:
    """A moment of a World, for :meth:`World.robot_free` to go on from without the goalie."""

    steps: int
    state: engine.State  # the engine's: step stamp, last time step, the ball's motion and rolling joint
    events: tuple[tuple[Any, ...], ...]  # the world's collision events so far (World._events)
    open: dict[int, int]  # the contacts under way: shape's index in the space -> event index


class World:
    """One trial's physics: a ball, ten static players, walls, a goal area and the goalie.

    >>> from delibctl.world.field import Scenario
    >>> w = World(WorldConfig(), Scenario(0, (), (2.0, 4.3), (0.0, -7.0)))
    >>> w.advance(100) and w.observe().ball_position[1] < 4.3
    True
    """

    def __init__(
        self,
        cfg: WorldConfig,
        scenario: Scenario,
        *,
        with_robot: bool = True,
        end_on_touch: bool = True,
        robot_start: Vec | None = None,
    ) -> None:
        self.cfg = cfg
        self.scenario = scenario
        self.dt = cfg.dt
        self.steps = 0
        self.limit_steps = int(round(cfg.time_limit / cfg.dt))
        self.outcome: str | None = None
        self._ended: list[str] = []  # set by callbacks; a list so the step loop tests it cheaply
        self._events: list[list[Any]] = []
        self._open: dict[int, int] = {}
        self._substep = 0  # index of the running step within an advance call (another pymunk's event steps)
        self._queued: list[bool] = []  # a callback left something queued in the space (engine_steps)
        self.end_on_touch = end_on_touch

        space = pymunk.Space()
        space.collision_slop = 0.0005  # the default 0.1 is 10 cm in metres
        space.iterations = 10
        self.space = space
        static = space.static_body
        # Everything is added in one space.add call at the end (pymunk adds the bodies first,
        # then shapes and constraints in the order given: the same engine state, hash ids and
        # solver order as adding them one by one, for a fraction of the Python calls).
        self._adding: list[Any] = []
        self._add_walls(static)
        self._add_goal(static)
        for p in scenario.players:
            shape = pymunk.Circle(static, cfg.player_radius, p)
            self._material(shape, PLAYER, BALL)
            self._adding.append(shape)

        moment = pymunk.moment_for_circle(cfg.ball_mass, 0, cfg.ball_radius)
        self.ball = pymunk.Body(cfg.ball_mass, moment)
        self.ball.position = scenario.ball_position
        self.ball.velocity = scenario.ball_velocity
        ball_shape = pymunk.Circle(self.ball, cfg.ball_radius)
        ball_shape.elasticity = cfg.restitution
        # friction: pymunk's default 0.0 (no spin, so rebound angles are the mirror law's)
        ball_shape.collision_type = BALL
        ball_shape.filter = _filter(BALL, WALL | PLAYER | ROBOT | GOAL)
        # Rolling resistance: a velocity-only pivot to the ground whose force is capped at
        # m * deceleration decelerates the ball at a constant rate and stops it (in C, per step).
        rolling = pymunk.PivotJoint(static, self.ball, (0, 0), (0, 0))
        rolling.max_bias = 0.0
        rolling.max_force = cfg.ball_mass * cfg.rolling_deceleration
        self._adding += (self.ball, ball_shape, rolling)
        self._rolling = rolling

        self.robot: pymunk.Body | None = None
        if with_robot:
            self._add_robot(static, robot_start or guard_position(cfg))
        space.add(*self._adding)
        del self._adding

        queued = self._queued
        # Guarded: the many-step loop must hear of anything a callback leaves queued (engine.guarded).
        for kind in (WALL, PLAYER, ROBOT):
            space.on_collision(BALL, kind, begin=engine.guarded(space, queued, self._on_begin),
                               post_solve=engine.guarded(space, queued, self._on_post_solve))
        space.on_collision(BALL, GOAL, begin=engine.guarded(space, queued, self._on_goal))
        self._step = engine.engine_step(space)
        self._steps = engine.engine_steps(space, self, queued)
        self._event_step = self._step_counter()
        self._end_of_trial = self._end_rule()

    def snapshot(self) -> Snapshot | None:
        """What :meth:`robot_free` needs to go on from now without the goalie; None while the
        ball is in contact with anything (or just was: the engine caches the contact), or where
        this pymunk offers no way to restore it (engine.capture)."""
        state = engine.capture(self.space, self.ball, self._rolling)
        if state is None:
            return None
        index = {id(shape): i for i, shape in enumerate(self.space.shapes)}
        return Snapshot(self.steps, state, tuple(tuple(e) for e in self._events),
                        {index[k]: v for k, v in self._open.items()})

    @classmethod
    def robot_free(cls, cfg: WorldConfig, scenario: Scenario, snapshot: Snapshot) -> World:
        """The robot-free world of ``scenario`` as it was at ``snapshot`` (of its trial's world):
        the space built anew without the goalie, given the step stamp, the ball's motion and its
        rolling joint's accumulated impulse (engine.restore), and the events and step count so far.

        Before the goalie first touches the ball the ball's path does not depend on it, so this
        world goes on exactly as the robot-free run of the same scene from its start does, bit
        for bit (tests/test_world.py holds every field of the forecast to it): how a touched
        trial's forecast continues from the touch instead of re-running the trial (trial.py).
        """
        world = cls(cfg, scenario, with_robot=False, end_on_touch=False)
        engine.restore(world.space, world.ball, world._rolling, snapshot.state)
        world.steps = snapshot.steps
        world._events = [list(e) for e in snapshot.events]
        shapes = list(world.space.shapes)
        world._open = {id(shapes[i]): v for i, v in snapshot.open.items()}
        world._event_step = world._step_counter()  # counting on from the snapshot's step
        return world

    # -- construction -------------------------------------------------------------------
    def _material(self, shape: pymunk.Shape, category: int, mask: int) -> None:
        shape.elasticity = 1.0  # restitution is the product: ball 0.9 x 1.0
        # friction stays pymunk's default 0.0 (frictionless: the mirror law); not set, since
        # every attribute write on a pymunk shape is a Python-level call, once per shape per trial.
        shape.collision_type = category
        shape.filter = _filter(category, mask)

    def _add_walls(self, static: pymunk.Body) -> None:
        w, l, r = self.cfg.field_width, self.cfg.field_length, self.cfg.wall_radius
        # Thick segments centred one radius outside each edge: their surface is the field edge.
        corners = [(-r, -r), (w + r, -r), (w + r, l + r), (-r, l + r)]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            seg = pymunk.Segment(static, a, b, r)
            self._material(seg, WALL, BALL)
            self._adding.append(seg)

    def _add_goal(self, static: pymunk.Body) -> None:
        x0, y0, x1, y1 = goal_rect(self.cfg)
        box = pymunk.Poly(static, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        box.sensor = True
        self._material(box, GOAL, BALL)
        self._adding.append(box)

    def _add_robot(self, static: pymunk.Body, start: Vec) -> None:
        cfg = self.cfg
        robot = pymunk.Body(cfg.robot_mass, math.inf)
        robot.position = start
        shape = pymunk.Circle(robot, cfg.robot_radius)
        self._material(shape, ROBOT, BALL)
        # The drive: a kinematic setpoint body and a velocity-only pivot whose force is capped
        # at m * a_max, so the engine enforces the acceleration limit every step.
        drive = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        drive.position = start
        joint = pymunk.PivotJoint(drive, robot, (0, 0), (0, 0))
        joint.max_bias = 0.0
        joint.max_force = cfg.robot_mass * cfg.robot_max_acceleration
        self._adding += (robot, shape, drive, joint)
        self.robot, self._drive = robot, drive

    # -- callbacks ----------------------------------------------------------------------
    def _step_counter(self) -> Callable[[], int]:
        """The index (from the trial's start) of the step running now, as the callbacks see it.

        The engine's own count where it can be read (engine.step_index: the step loop need not
        write the index down at every step); with another pymunk the world's count plus the
        loop's ``_substep``."""
        index = engine.step_index(self.space, self.steps)
        if index is None:
            return lambda: self.steps + self._substep
        return index

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        other = arbiter.shapes[1]
        n = arbiter.normal  # from the ball towards the obstacle
        v = self.ball.velocity
        self._open[id(other)] = len(self._events)
        kind = KIND[other.collision_type]
        step = self._event_step()
        # The last entry is the contact's last step, which post_solve moves on (see contacts).
        self._events.append([step, kind, (-n.x, -n.y), (v.x, v.y), (v.x, v.y), step])
        if kind == "robot" and self.end_on_touch and not self._ended:
            self._ended.append("intercepted")

    def _on_post_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        index = self._open.get(id(arbiter.shapes[1]))
        if index is not None:
            v = self.ball.velocity
            event = self._events[index]
            event[4] = (v.x, v.y)
            event[5] = self._event_step()  # post_solve runs on every step of a contact

    def _on_goal(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        v = tuple(self.ball.velocity)
        step = self._event_step()
        self._events.append([step, "goal", (0.0, 1.0), v, v, step])
        if not self._ended:
            self._ended.append("goal")

    # -- stepping -----------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.steps * self.dt

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def _end_rule(self) -> Callable[[int], str | None]:
        """The end-of-trial rule, the one place it is written: ``end(steps)`` is the trial's
        outcome once ``steps`` of its steps have run, or None while it goes on.

        A callback's end first (the goalie's touch, a goal: the first set, during the last step);
        else the ball slower than ``stop_speed`` (``Vec2d.length < stop_speed``): stopped; else
        ``limit_steps`` reached: timeout. Every stepping loop asks it after each run of steps
        (each control tick in the tick loops). A closure over what it reads, built once per
        World (the world's stop speed and time limit are fixed at its construction), and the
        speed compared squared (:func:`squared_speed_bound`: the same decision), because the
        tick loops call it every tick: so asking it costs them what the tests written into each
        loop did (docs/performance.md).
        """
        ended, velocity_of, ball = self._ended, engine.velocity, engine.handle(self.ball)
        slow, limit = squared_speed_bound(self.cfg.stop_speed), self.limit_steps

        def end(steps: int) -> str | None:
            if ended:
                return ended[0]
            v = velocity_of(ball)
            if v.x**2 + v.y**2 < slow:  # Vec2d.length's square (its very floats) below the bound
                return "stopped"
            if steps >= limit:
                return "timeout"
            return None

        return end

    def advance(self, n: int) -> int:
        """Step up to ``n`` physics steps, stopping at the step the trial ends; returns steps run."""
        if self.outcome is not None:
            return 0
        n = min(n, self.limit_steps - self.steps)
        ran = self._steps(n, self.dt, self._ended) if n > 0 else 0
        self._finish_advance(ran)
        return ran

    def advance_tracking(self, tick_steps: int, positions: list[Vec]) -> None:
        """Step until the trial ends, appending the ball's position after every ``tick_steps``
        steps (and after the last): what a loop of ``advance(tick_steps)`` and
        ``ball_state()[0]`` does, in one call (the robot-free forecast runs it every tick, for
        nearly half of a trial's ticks: so nothing but the step runs and the end rule per tick)."""
        run, dt, ended, end = self._steps, self.dt, self._ended, self._end_of_trial
        getp, ball = engine.position, engine.handle(self.ball)
        limit = self.limit_steps
        steps, outcome = self.steps, self.outcome
        while outcome is None:
            n = tick_steps if steps + tick_steps <= limit else limit - steps
            if n > 0:
                steps += run(n, dt, ended)
                self.steps = steps  # (another pymunk's callbacks count from it)
            p = getp(ball)
            positions.append((p.x, p.y))
            outcome = end(steps)
        self.steps, self.outcome, self._substep = steps, outcome, 0

    def advance_recording(self, n: int, rows: list[tuple[float, ...]]) -> int:
        """As :meth:`advance`, appending (t, ball x, y, vx, vy, robot x, y, vx, vy) every step."""
        if self.outcome is not None:
            return 0
        n = min(n, self.limit_steps - self.steps)
        # The engine's getters, not pymunk's properties: a recorded trial reads four vectors a
        # step (~7,700 steps for the report's example trial), and each property builds a Vec2d.
        getp, getv, ball = engine.position, engine.velocity, engine.handle(self.ball)
        robot = None if self.robot is None else engine.handle(self.robot)
        ran = n
        for i in range(n):
            self._substep = i
            self._step(self.dt)
            bp, bv = getp(ball), getv(ball)
            if robot is not None:
                rp, rv = getp(robot), getv(robot)
                rows.append(((self.steps + i + 1) * self.dt, bp.x, bp.y, bv.x, bv.y, rp.x, rp.y, rv.x, rv.y))
            else:
                rows.append(((self.steps + i + 1) * self.dt, bp.x, bp.y, bv.x, bv.y, math.nan, math.nan, 0.0, 0.0))
            if self._ended:
                ran = i + 1
                break
        self._finish_advance(ran)
        return ran

    def _finish_advance(self, ran: int) -> None:
        """The end of :meth:`advance` and :meth:`advance_recording`: ``ran`` steps done, the rule asked."""
        self._substep = 0
        self.steps += ran
        self.outcome = self._end_of_trial(self.steps)

    def advance_controlled(
        self, n: int, tick_steps: int, control: Callable[[float, Vec, Vec, Vec], Vec], track: list[Vec]
    ) -> int:
        """Step up to ``n`` physics steps under the sequencing layer; returns the steps run.

        Every ``tick_steps`` steps (counted from this call) the ball's position is appended to
        ``track`` and the goalie's velocity setpoint becomes ``control(t, robot position, ball
        position, robot velocity)``; between ticks only ``space.step`` runs. Exactly what a loop of
        :meth:`mark`, ``drive(control(...))`` and ``advance(tick_steps)`` does, in one call:
        the per-tick bookkeeping is what the trial loop pays on top of the engine.
        """
        robot = self.robot
        if self.outcome is not None or robot is None:
            return 0 if self.outcome is not None else self.advance(n)
        run, dt, ended, end_of_trial = self._steps, self.dt, self._ended, self._end_of_trial
        getp, getv, setv = engine.position, engine.velocity, engine.set_velocity
        ball, body, drive = engine.handle(self.ball), engine.handle(robot), engine.handle(self._drive)
        setpoint = self._drive_velocity
        start = steps = self.steps
        end = steps + n
        last = min(end, self.limit_steps)  # no tick runs past the call's end or the trial's time limit
        near = self.watch if self.end_on_touch else 0.0
        try:
            while steps < end:
                p, r, u = getp(ball), getp(body), getv(body)
                bp = (p.x, p.y)
                track.append(bp)
                if near and (p.x - r.x) ** 2 + (p.y - r.y) ** 2 < near:  # a touch may come in this tick
                    self.before_touch = self.snapshot() or self.before_touch
                velocity = control(steps * dt, (r.x, r.y), bp, (u.x, u.y))
                if setpoint != velocity:
                    setv(drive, velocity)
                    setpoint = velocity
                k = tick_steps if steps + tick_steps <= last else last - steps
                ran = 0
                if k > 0:
                    ran = run(k, dt, ended)
                steps += ran
                self.steps = steps
                outcome = end_of_trial(steps)
                if outcome is not None:
                    self.outcome = outcome
                    break
        finally:
            self._drive_velocity = setpoint
        return steps - start

    # -- the goalie's interface ---------------------------------------------------------
    def mark(self, track: list[Vec]) -> None:
        """Append the ball's position now to ``track`` (what :meth:`advance_controlled` does per tick)."""
        p = engine.position(engine.handle(self.ball))
        track.append((p.x, p.y))

    def confirm(self, steps: int, run: Callable[[int], int] | None = None) -> str:
        """After the goalie's first touch: run ``steps`` more steps; returns the final outcome.

        A touch is an interception only if the ball does not then enter the goal within the
        window (a deflection into the goal is a goal conceded). ``run(n)`` steps the world up to
        ``n`` steps under the caller's control (the sequencing layer holding the goalie where
        it touched the ball); without it the goalie is simply told to stop.
        """
        if self.outcome != "intercepted":
            return self.outcome or "timeout"
        self.outcome = None
        self._ended.clear()
        self.end_on_touch = False
        if run is None:
            self.drive((0.0, 0.0))
            run = self.advance
        end = self.steps + steps
        while self.outcome is None and self.steps < end:
            run(end - self.steps)
        # Anything but a goal in the window (the ball stopped, or the window passed): it was stopped.
        outcome = "goal" if self.outcome == "goal" else "intercepted"
        self.outcome = outcome
        return outcome

    def observe(self) -> Observation:
        bp, bv = self.ball.position, self.ball.velocity
        if self.robot is None:
            rp, rv = guard_position(self.cfg), (0.0, 0.0)
        else:
            p, v = self.robot.position, self.robot.velocity
            rp, rv = (p.x, p.y), (v.x, v.y)
        return Observation(self.t, (bp.x, bp.y), (bv.x, bv.y), rp, rv)

    def drive(self, velocity: Vec) -> None:
        """Set the goalie's velocity setpoint (the sequencing layer's only handle)."""
        if self._drive_velocity != velocity and self.robot is not None:
            self._drive.velocity = velocity
            self._drive_velocity = velocity

    _drive_velocity: Vec = (0.0, 0.0)
    # :meth:`advance_controlled` takes a :meth:`snapshot` (for :meth:`robot_free`) at the
    # start of every tick that begins with the ball's and goalie's centres closer than
    # ``sqrt(watch)`` (0: never), before the goalie's first touch: ``before_touch``, the last
    # one taken (none while the ball is in contact).
    watch: float = 0.0
    before_touch: Snapshot | None = None

    def ball_state(self) -> tuple[Vec, Vec]:
        p, v = self.ball.position, self.ball.velocity
        return (p.x, p.y), (v.x, v.y)

    @property
    def events(self) -> tuple[CollisionEvent, ...]:
        return tuple(CollisionEvent(s, k, n, vb, va) for s, k, n, vb, va, _ in self._events)

    @property
    def contacts(self) -> tuple[tuple[int, int], ...]:
        """(first step, last step) of every contact that can turn the ball, in the order they
        began (the goal area is a sensor: not one). Only these turn the ball's path (and the
        rolling joint's settling just after them): world/ceiling.py relies on it. The last step
        is the last on which the engine solved the contact (post_solve runs on each)."""
        return tuple((e[0], e[5]) for e in self._events if e[1] != "goal")

    @property
    def event_count(self) -> int:
        return len(self._events)
