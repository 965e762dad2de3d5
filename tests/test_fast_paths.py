"""The fast paths of issue 6 compute exactly what the straightforward code they replaced did.

Each optimisation in docs/performance.md keeps results bit-identical; these tests hold each one
against a reference written the plain way (the code as it was), on many random inputs.
"""

from __future__ import annotations

import math
import pickle
import random
from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.deliberation.base import InterceptionPlan, meeting_box
from delibctl.deliberation.qualitative import signs
from delibctl.sequencing import BRAKE_MARGIN, Sequencer
from delibctl.trial import run_trial
from delibctl.world.field import draw_scenario
from delibctl.world.scene import Hit, Scene
from delibctl.world.simulator import KIND, OBSTACLES, Observation, World, squared_speed_bound

W = DEFAULT.world


@pytest.fixture(scope="module")
def processes():
    return build_processes(DEFAULT)


def random_rays(n: int, seed: int):
    rnd = random.Random(seed)
    for _ in range(n):
        a = rnd.uniform(-math.pi, math.pi)
        yield (rnd.uniform(0.05, 3.95), rnd.uniform(0.05, 4.95)), (math.cos(a), math.sin(a)), rnd.uniform(0.0, 25.0)


def scenes(n: int):
    for k in range(n):
        world = World(W, draw_scenario(W, k, seeding.rng(k, 0)))
        yield world, Scene(world.space, W.ball_radius)


def observations(rnd: random.Random, n: int, slowest: float):
    """Four random observations (the ball anywhere, at ``slowest`` to 8 m/s) in each of ``n``
    scenes: (scene, observation)."""
    for _world, scene in scenes(n):
        for _ in range(4):
            a, speed = rnd.uniform(-math.pi, math.pi), rnd.uniform(slowest, 8.0)
            yield scene, Observation(0.0, (rnd.uniform(0.1, 3.9), rnd.uniform(0.35, 4.9)),
                                     (speed * math.cos(a), speed * math.sin(a)), (2.0, 0.45), (0.0, 0.0))


def reference_first_hit(scene: Scene, start, direction, distance, mask=OBSTACLES):
    """Scene.first_hit as it was: every hit listed, the leaving ones skipped, the least alpha."""
    if distance <= 0:
        return None
    sx, sy = start
    dx, dy = direction
    end = (sx + dx * distance, sy + dy * distance)
    best = None
    for info in scene._space.segment_query(start, end, scene._radius, scene._filters[mask]):
        n = info.normal
        if n.x * dx + n.y * dy >= 0.0:
            continue
        if best is None or info.alpha < best.alpha:
            best = info
    if best is None:
        return None
    a = best.alpha * distance
    return Hit(a, (sx + dx * a, sy + dy * a), (best.normal.x, best.normal.y), KIND[best.shape.collision_type])


def test_first_hit_equals_the_full_scan():
    checked = 0
    for _, scene in scenes(20):
        for start, direction, distance in random_rays(200, checked):
            for mask in scene._filters:
                assert scene.first_hit(start, direction, distance, mask) == reference_first_hit(
                    scene, start, direction, distance, mask)
                checked += 1
        # starting on a surface and leaving it: the fast path must fall back to the full scan
        hit = scene.first_hit((2.0, 2.5), (0.0, -1.0), 10.0, OBSTACLES)
        if hit is not None:
            back = hit.normal  # away from the obstacle the ball is touching
            assert scene.first_hit(hit.centre, back, 5.0) == reference_first_hit(scene, hit.centre, back, 5.0)
    assert checked > 10_000


def test_chain_samples_in_box_equal_the_filtered_samples(processes):
    box = meeting_box(W)
    x0, x1, y0, y1 = box
    for scene, obs in observations(random.Random(3), 30, 0.3):
        for proc in processes.values():
            chain = proc.chain(scene, obs, max(proc.links))
            for spacing in (0.05, 0.013, 0.7):
                want = [s for s in chain.samples(spacing) if y0 <= s[2] <= y1 and x0 <= s[1] <= x1]
                assert list(chain.samples_in(spacing, box)) == want


def test_chain_positions_equal_position_one_by_one(processes):
    """Chain.positions (evaluation's batch form) against position() at each time, and the
    batch score against the score written plainly, on random predictions of every process."""
    from delibctl import evaluation

    rnd = random.Random(5)
    at = tuple(k * 0.05 for k in range(1, 41))
    for scene, obs in observations(rnd, 30, 0.0):
        for proc in processes.values():
            for links in proc.links:
                chain = proc.chain(scene, obs, links)
                ts = tuple(sorted(rnd.uniform(-0.1, 6.0) for _ in range(30))) + at + (math.inf,)
                ts = tuple(sorted(ts))
                assert chain.positions(ts) == [chain.position(t) for t in ts]
                truth = [(rnd.uniform(0, 4), rnd.uniform(0, 5)) for _ in at]
                plain = sum(math.hypot(chain.position(t)[0] - x, chain.position(t)[1] - y)
                            for t, (x, y) in zip(at, truth)) / len(at)
                assert evaluation.mean_distance(chain, at, truth) == plain
                assert evaluation.score(chain, at, lambda t, truth=truth: truth[at.index(t)]) == plain


def reference_qualitative(proc, velocity, normal):
    """QualitativeProcess.respond as it was: the sign calculus in numpy, every query."""
    key = signs(np.array([[*velocity], [*normal]]), proc._deadband).reshape(4)
    distance = (proc._keys != key).sum(axis=1)
    match = np.flatnonzero(distance == distance.min())
    outcomes = proc._outcomes[match]
    uniq, first, counts = np.unique(outcomes, axis=0, return_index=True, return_counts=True)
    best = max(range(len(uniq)), key=lambda i: (counts[i], -first[i]))
    sx, sy = int(uniq[best][0]), int(uniq[best][1])
    ratio = float(proc._ratio[match][(outcomes == uniq[best]).all(axis=1)].mean())
    vx, vy = abs(velocity[0]) * sx, abs(velocity[1]) * sy
    norm = math.hypot(vx, vy)
    speed = math.hypot(*velocity) * ratio
    if norm < 1e-12:
        return (0.0, 0.0)
    return (vx / norm * speed, vy / norm * speed)


def reference_quantitative(proc, velocity, normal):
    """QuantitativeProcess.respond written plainly: row-wise distances, the matched outcome
    turned from its normal onto the query's and scaled by the speed ratio."""
    cases = proc_cases(proc)
    v, n, r = cases
    q = np.array([velocity[0] / 8.0, velocity[1] / 8.0, normal[0], normal[1]])
    i = int(np.argmin(((np.concatenate([v / 8.0, n], axis=1) - q) ** 2).sum(axis=1)))
    angle = math.atan2(normal[1], normal[0]) - math.atan2(n[i, 1], n[i, 0])
    c, s = math.cos(angle), math.sin(angle)
    scale = math.hypot(*velocity) / max(math.hypot(*v[i]), 1e-12)
    ox, oy = r[i]
    return ((c * ox - s * oy) * scale, (s * ox + c * oy) * scale)


def proc_cases(proc):
    from delibctl.deliberation.knowledge import acquire, as_arrays

    return as_arrays(acquire(DEFAULT.world, DEFAULT.processes, DEFAULT.knowledge).quantitative_cases)


def queries(n: int, seed: int):
    rnd = random.Random(seed)
    edge = [0.0, -0.0, 1e-300, 0.2, -0.2, 1.0, -1.0, 5.0, 0.19999999999999998]
    for _ in range(n):
        if rnd.random() < 0.3:
            yield (rnd.choice(edge) * rnd.choice((1, 3, 7)), rnd.choice(edge)), (rnd.choice(edge), rnd.choice(edge))
        else:
            a, b, s = rnd.uniform(-math.pi, math.pi), rnd.uniform(-math.pi, math.pi), rnd.uniform(0.0, 8.0)
            yield (s * math.cos(a), s * math.sin(a)), (math.cos(b), math.sin(b))


def test_qualitative_memo_answers_as_the_sign_calculus(processes):
    proc = processes["qualitative"]
    for velocity, normal in queries(5000, 1):
        assert proc._key(velocity, normal) == tuple(
            int(x) for x in signs(np.array([[*velocity], [*normal]]), proc._deadband).reshape(4))
        assert proc.respond(velocity, normal, "wall") == reference_qualitative(proc, velocity, normal)


def test_quantitative_columns_find_the_same_case(processes):
    proc = processes["quantitative"]
    for velocity, normal in queries(5000, 2):
        if math.hypot(*normal) < 1e-6:
            continue  # a contact normal is a unit vector; the plain angle of a zero one is arbitrary
        assert proc.respond(velocity, normal, "wall") == pytest.approx(reference_quantitative(proc, velocity, normal), abs=1e-9)


def reference_tick(seq: Sequencer, t, position, ball, velocity=None):
    """Sequencer.tick's setpoint law written plainly (min/max and a helper per edge)."""
    def cap(v, p, bounds, a):
        if v > 0:
            return min(v, BRAKE_MARGIN * math.sqrt(2 * a * max(bounds[1] - p, 0.0)))
        if v < 0:
            return max(v, -BRAKE_MARGIN * math.sqrt(2 * a * max(p - bounds[0], 0.0)))
        return v

    target = seq.plan.target if seq.plan is not None else seq.shadow(ball)
    tx = min(max(target[0], seq._x[0]), seq._x[1])
    ty = min(max(target[1], seq._y[0]), seq._y[1])
    px, py = position
    dx, dy = tx - px, ty - py
    d = math.hypot(dx, dy)
    a, vmax = seq.cfg.robot_max_acceleration, seq.cfg.robot_max_speed
    if d < 1e-4:
        return (0.0, 0.0)
    rush = seq.plan is not None and seq.plan.rush and d >= seq._reach  # no rushing once there
    speed = vmax if rush else min(vmax, BRAKE_MARGIN * math.sqrt(2 * a * d))
    vx, vy = cap(dx / d * speed, px, seq._x, a), cap(dy / d * speed, py, seq._y, a)
    if velocity is not None:
        # the goalie faster towards an edge than it could shed: that axis brakes alone
        bx = cap(velocity[0], px, seq._x, a) != velocity[0]
        by = cap(velocity[1], py, seq._y, a) != velocity[1]
        if bx and not by:
            vy = velocity[1]
        elif by and not bx:
            vx = velocity[0]
    return (vx, vy)


def test_tick_setpoints_equal_the_plain_law():
    rnd = random.Random(4)
    for _ in range(20_000):
        seq = Sequencer(W)
        if rnd.random() < 0.8:
            target = (rnd.uniform(-0.5, 4.5), rnd.uniform(-0.5, 5.5)) if rnd.random() < 0.9 else (2.0, 0.45)
            seq.plan = InterceptionPlan(target, 100.0, rush=rnd.random() < 0.3)
        position = (rnd.uniform(0.0, 4.0), rnd.uniform(0.0, 5.0))
        ball = (rnd.uniform(0.0, 4.0), rnd.uniform(0.0, 5.0))
        if rnd.random() < 0.05:
            position = seq.plan.target if seq.plan is not None else seq.shadow(ball)
        velocity = None if rnd.random() < 0.3 else (rnd.uniform(-2.0, 2.0), rnd.uniform(-2.0, 2.0))
        want = reference_tick(seq, 1.0, position, ball, velocity)
        assert seq.tick(1.0, position, ball, velocity) == want


def test_controlled_advance_equals_the_tick_loop(processes):
    """World.advance_controlled against drive() + advance(tick) per tick, on whole trials."""
    tick = int(round(W.control_period / W.dt))
    for seed in range(12):
        scenario = draw_scenario(W, seed, seeding.rng(seed, 0))
        fast, slow = World(W, scenario), World(W, scenario)
        seq_fast, seq_slow = Sequencer(W), Sequencer(W)
        plan = InterceptionPlan((1.0 + seed * 0.2, 0.6), 1.0 + seed * 0.1)
        for s in (seq_fast, seq_slow):
            s.submit(plan, 0.05)
        track_fast: list = []
        track_slow: list = []
        while not fast.done:
            fast.advance_controlled(200, tick, seq_fast.tick, track_fast)
            end = slow.steps + 200
            while slow.steps < end and not slow.done:
                slow.mark(track_slow)
                p, b, v = slow.robot.position, slow.ball.position, slow.robot.velocity
                slow.drive(seq_slow.tick(slow.t, (p.x, p.y), (b.x, b.y), (v.x, v.y)))
                slow.advance(min(tick, end - slow.steps))
            assert track_fast == track_slow
            assert (fast.steps, fast.outcome, fast.ball_state()) == (slow.steps, slow.outcome, slow.ball_state())
            assert tuple(fast.robot.position) == tuple(slow.robot.position)
        assert slow.done and fast.events == slow.events


def test_tracking_advance_equals_the_plain_loop():
    """World.advance_tracking (the forecast's loop) against advance(tick) and ball_state() per
    tick, robot-free as the forecast runs it: the same positions, steps, outcome and events."""
    tick = int(round(W.control_period / W.dt))
    outcomes = set()
    for seed in range(16):
        scenario = draw_scenario(W, seed, seeding.rng(seed, 0))
        fast, slow = World(W, scenario, with_robot=False), World(W, scenario, with_robot=False)
        track_fast: list = [scenario.ball_position]
        track_slow: list = [scenario.ball_position]
        fast.advance_tracking(tick, track_fast)
        while not slow.done:
            slow.advance(tick)
            track_slow.append(slow.ball_state()[0])
        assert track_fast == track_slow
        assert (fast.steps, fast.outcome, fast.events) == (slow.steps, slow.outcome, slow.events)
        outcomes.add(fast.outcome)
    assert len(outcomes) > 1  # the scenes end in more than one way


def test_the_squared_speed_bound_decides_as_the_square_root():
    """World's end rule compares the ball's squared speed with squared_speed_bound(stop_speed)
    instead of its root with stop_speed: the same decision for every float, at the bound's
    very ulps, for the config's stop speed and for awkward ones (subnormal, huge, inf, 0, < 0, nan)."""
    rnd = random.Random(7)
    for stop in (W.stop_speed, 0.1, 1 / 3, 2.0, 7.77, 1e-160, 5e-324, 1e300, math.inf, 0.0, -1.0, math.nan):
        bound = squared_speed_bound(stop)
        near = [bound]
        for toward in (0.0, math.inf):
            s = bound
            for _ in range(300):
                s = math.nextafter(s, toward)
                near.append(s)
        top = min(2.0 * stop, 1e154) if stop > 0.0 else 1.0  # (a float's ** 2 past 1.8e308 raises)
        squares = []
        for _ in range(2000):
            speed, a = rnd.uniform(0.0, top), rnd.uniform(-math.pi, math.pi)
            squares.append((speed * math.cos(a)) ** 2 + (speed * math.sin(a)) ** 2)
        for s in [*near, *squares, 0.0, -0.0, 5e-324, math.inf, math.nan]:
            assert (s < bound) == (math.sqrt(s) < stop), (stop, s, bound)
    assert squared_speed_bound(W.stop_speed) != W.stop_speed**2  # why the bound is searched for


def _plain_end(world: World, steps: int) -> str | None:
    """The end-of-trial rule as it reads, on pymunk's own reads."""
    if world._ended:
        return world._ended[0]
    if world.ball.velocity.length < world.cfg.stop_speed:
        return "stopped"
    if steps >= world.limit_steps:
        return "timeout"
    return None


def _plain_trial(world: World, tick: int) -> tuple[list, int, str]:
    """A trial stepped with pymunk's Space.step one call at a time, stopping at the step a
    callback ends it and asking the plain rule after every ``tick`` steps: the ball's position
    after each tick, the steps run and the outcome."""
    steps, outcome, track = 0, None, []
    while outcome is None:
        for _ in range(min(tick, world.limit_steps - steps)):
            world.space.step(world.dt)
            steps += 1
            if world._ended:
                break
        track.append(tuple(world.ball.position))
        outcome = _plain_end(world, steps)
    return track, steps, outcome


def test_every_stepping_loop_ends_its_trials_where_the_plain_rule_does():
    """advance, advance_recording, advance_controlled and advance_tracking share one end rule
    (World._end_rule): each ends a trial at the step, and with the outcome, that pymunk's own
    step and the rule written plainly give, robot-free and with the goalie parked on the ball's
    way, at the default time limit and stop speed, at a time limit short enough (not a whole
    number of ticks) to time out, and at a higher stop speed."""
    tick = int(round(W.control_period / W.dt))
    seen = set()
    for cfg in (W, replace(W, time_limit=1.2345), replace(W, stop_speed=0.3)):
        for seed in range(10):
            scenario = draw_scenario(cfg, seed, seeding.rng(seed, 0))
            (x, y), (vx, vy) = scenario.ball_position, scenario.ball_velocity
            parked = (min(max(x + 0.2 * vx, 0.3), 3.7), min(max(y + 0.2 * vy, 0.3), 4.7))  # 0.2 s ahead
            for robot in (False, True):
                new = partial(World, cfg, scenario, with_robot=robot, robot_start=parked)
                track, steps, outcome = _plain_trial(new(), tick)
                seen.add(outcome)
                ends = []
                world = new()
                while not world.done:
                    world.advance(tick)
                ends.append(("advance", world.steps, world.outcome, world.ball_state()[0]))
                world = new()
                rows: list = []
                while not world.done:
                    world.advance_recording(tick, rows)
                ends.append(("advance_recording", world.steps, world.outcome, world.ball_state()[0]))
                # Its rows are the bodies' own state: the ball's at every tick's end as the plain
                # loop saw it, and the last row both bodies' as pymunk gives them at the end.
                assert len(rows) == world.steps
                assert [r[1:3] for r in rows[tick - 1::tick]] == track[:len(rows) // tick]
                assert rows[-1][1:5] == (*world.ball.position, *world.ball.velocity)
                if robot:
                    assert rows[-1][5:] == (*world.robot.position, *world.robot.velocity)
                world = new()
                if robot:
                    ticks: list = []
                    while not world.done:
                        world.advance_controlled(200, tick, lambda t, r, b, v: (0.0, 0.0), ticks)
                    assert ticks[1:] == track[:-1]  # the ball at each tick's start
                    ends.append(("advance_controlled", world.steps, world.outcome, world.ball_state()[0]))
                else:
                    ticks = []
                    world.advance_tracking(tick, ticks)
                    assert ticks == track
                    ends.append(("advance_tracking", world.steps, world.outcome, world.ball_state()[0]))
                for loop, *end in ends:
                    assert end == [steps, outcome, track[-1]], (loop, seed, robot, cfg.time_limit, cfg.stop_speed)
    assert seen == {"intercepted", "goal", "stopped", "timeout"}  # every end the rule has


def test_trial_results_survive_pickling(processes):
    for i in range(5):
        result = run_trial(DEFAULT, seeding.trial_seed(1, 1, i), FixedSelector("quantitative", 100.0), processes,
                           score_all_budgets=True)
        back = pickle.loads(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
        assert back == result and back.scenario == result.scenario
        assert type(back.samples[0]) is type(result.samples[0]) and back.samples[0].reward == result.samples[0].reward
