"""The sequencing layer (Figure 3): plans take effect after their modelled compute time, are
held until the ball has passed, and are realised within the goalie's limits and box; without a
plan the goalie shadows the ball."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.deliberation.base import InterceptionPlan
from delibctl.sequencing import BRAKE_MARGIN, Sequencer
from delibctl.trial import run_trial
from delibctl.world.field import contact_radius, goal_rect, goalie_box, guard_position
from delibctl.world.simulator import World

CFG = DEFAULT
W = CFG.world
GUARD = guard_position(W)
TICK = W.control_period
# A ball far up the field on the goal's centre line: its shadow point is the guard position.
CENTRED = (W.field_width / 2, 4.3)
CONTACT = contact_radius(W)


def heading(v: tuple[float, float]) -> tuple[float, float]:
    n = math.hypot(*v)
    return (v[0] / n, v[1] / n)


def test_a_plan_takes_effect_only_after_its_compute_time():
    seq = Sequencer(W)
    assert seq.shadow(CENTRED) == GUARD
    plan = InterceptionPlan((3.0, 1.0), 1.5)
    seq.submit(plan, effective_at=0.07)
    for k in range(7):  # 0.00 .. 0.06 s: still the old behaviour (shadowing, and it is there)
        assert seq.tick(k * TICK, GUARD, CENTRED) == (0.0, 0.0)
        assert seq.plan is None
    v = seq.tick(0.07, GUARD, CENTRED)
    assert seq.plan == plan
    assert heading(v) == pytest.approx(heading((3.0 - GUARD[0], 1.0 - GUARD[1])))


def test_the_current_plan_runs_until_the_next_takes_effect():
    seq = Sequencer(W)
    first, second = InterceptionPlan((3.0, 1.0), 2.0), InterceptionPlan((1.0, 1.0), 2.0)
    seq.submit(first, 0.0)
    seq.tick(0.0, GUARD, CENTRED)
    seq.submit(second, 0.3)
    for t in (0.1, 0.2, 0.29):
        assert seq.tick(t, GUARD, CENTRED)[0] > 0  # still heading right, for the first plan
    assert seq.tick(0.3, GUARD, CENTRED)[0] < 0  # now left
    assert [r.target for r in seq.reports] == [(3.0, 1.0)]
    assert seq.reports[0].adopted_at == 0.0


def test_a_later_submission_replaces_a_pending_one():
    seq = Sequencer(W)
    seq.submit(InterceptionPlan((3.0, 1.0), 2.0), 0.1)
    seq.submit(InterceptionPlan((1.0, 1.0), 2.0), 0.2)
    assert seq.tick(0.15, GUARD, CENTRED) == (0.0, 0.0)
    assert seq.tick(0.2, GUARD, CENTRED)[0] < 0


def test_an_inconclusive_deliberation_keeps_the_plan_and_a_conclusive_no_plan_drops_it():
    seq = Sequencer(W)
    ball = (1.0, 3.0)  # off the centre line: its shadow point is not the guard position
    shadow = seq.shadow(ball)
    assert math.dist(shadow, GUARD) > 0.05
    plan = InterceptionPlan((3.0, 1.0), 2.0)
    seq.submit(plan, 0.0)
    seq.tick(0.0, GUARD, ball)
    seq.submit(None, 0.1, conclusive=False)  # "cannot tell": keep going
    seq.tick(0.1, GUARD, ball)
    assert seq.plan == plan
    seq.submit(None, 0.2, conclusive=True)  # "no threat": back to shadowing the ball
    seq.tick(0.2, (3.0, 1.0), ball)
    assert seq.plan is None
    v = seq.tick(0.21, (3.0, 1.0), ball)
    assert heading(v) == pytest.approx(heading((shadow[0] - 3.0, shadow[1] - 1.0)))


def test_without_a_plan_the_goalie_shadows_the_ball():
    """The fallback stands on the line from the ball to the goal's centre, at the guard
    position's depth, within the goal mouth."""
    seq = Sequencer(W)
    gx0, _, gx1, gy = goal_rect(W)
    centre = ((gx0 + gx1) / 2, gy)
    line = GUARD[1]
    rng = seeding.rng(6, 6)
    inside = clamped = 0
    for _ in range(300):
        far = float(rng.uniform(line + 0.05, W.field_length))
        near = float(rng.uniform(line + 0.05, 1.0))  # close to the goal: often beside the mouth
        ball = (float(rng.uniform(0.05, W.field_width - 0.05)), far if rng.random() < 0.5 else near)
        sx, sy = seq.shadow(ball)
        assert sy == line
        assert gx0 <= sx <= gx1
        # Unclamped, the point is on the ball-to-goal-centre line (zero cross product) ...
        cross = (sx - ball[0]) * (centre[1] - ball[1]) - (sy - ball[1]) * (centre[0] - ball[0])
        if gx0 < sx < gx1:
            assert abs(cross) < 1e-9, ball
            inside += 1
        else:  # ... and clamped to the mouth, the line would have crossed the depth beyond it
            x = ball[0] + (centre[0] - ball[0]) * (ball[1] - line) / (ball[1] - centre[1])
            assert (x <= gx0 and sx == gx0) or (x >= gx1 and sx == gx1), (ball, x)
            clamped += 1
        # With no plan the goalie heads for that point.
        pos = (float(rng.uniform(0.2, 3.8)), float(rng.uniform(0.45, 1.7)))
        v = seq.tick(0.0, pos, ball)
        assert seq.plan is None
        if math.dist(pos, (sx, sy)) > 1e-3 and math.hypot(*v) > 1e-9:
            assert v[0] * (sx - pos[0]) + v[1] * (sy - pos[1]) > 0
    assert inside > 100 and clamped > 10
    # A ball level with (or behind) the guard line: straight across, still within the mouth.
    assert seq.shadow((1.5, 0.35)) == (1.5, line)
    assert seq.shadow((3.9, 0.35)) == (gx1, line)
    assert seq.shadow((0.2, 0.5)) == (gx0, line)  # the line from there crosses the depth at 0.725


def test_a_plan_is_held_until_the_ball_has_passed_and_reports_whether_it_was_reached():
    seq = Sequencer(W)
    target = (2.5, 0.8)
    plan = InterceptionPlan(target, 0.5)
    seq.submit(plan, 0.0)
    seq.tick(0.0, GUARD, (2.5, 3.0))
    seq.tick(0.3, (2.5, 0.8 + W.robot_radius / 4), (2.5, 1.8))  # close enough: reached
    # Before its moment the plan holds even with the ball moving away, out of touch.
    seq.tick(0.4, target, (2.5, 2.0))
    assert seq.plan == plan
    # Past its moment, but the ball (late) is still coming: held.
    seq.tick(0.5 + TICK, target, (2.5, 1.5))
    seq.tick(0.5 + 2 * TICK, target, (2.5, 1.2))
    assert seq.plan == plan
    # In touch, even moving away: held.
    seq.tick(0.5 + 3 * TICK, target, (2.5, 0.8 + CONTACT / 2))
    seq.tick(0.5 + 4 * TICK, target, (2.5, 0.8 + CONTACT * 0.9))
    assert seq.plan == plan
    # Moving away and out of touch: the ball has passed, the plan is spent.
    seq.tick(0.5 + 5 * TICK, target, (2.5, 0.8 + CONTACT * 1.5))
    assert seq.plan is None
    (report,) = seq.reports
    assert (report.target, report.adopted_at, report.ball_time) == ((2.5, 0.8), 0.0, 0.5)
    assert report.reached_at == 0.3
    seq.finish()
    assert len(seq.reports) == 1  # nothing open to close


def test_finish_closes_an_open_plan_unreached():
    seq = Sequencer(W)
    seq.submit(InterceptionPlan((3.5, 1.5), 3.0), 0.0)
    seq.tick(0.0, GUARD, CENTRED)
    seq.finish()
    (report,) = seq.reports
    assert report.reached_at is None and seq.plan is None


def test_commands_respect_speed_braking_rush_and_the_goalie_box():
    seq = Sequencer(W)
    a, vmax = W.robot_max_acceleration, W.robot_max_speed
    x_lo, x_hi, y_lo, y_hi = goalie_box(W)
    assert (y_lo, y_hi) == (W.goal_depth + W.robot_radius, W.goal_depth + W.defence_band)
    rng = seeding.rng(5, 5)
    rushed_full = 0
    for k in range(1000):
        target = (float(rng.uniform(-1, 5)), float(rng.uniform(-1, 6)))  # even off the field
        pos = (float(rng.uniform(x_lo, x_hi)), float(rng.uniform(y_lo, y_hi)))
        rush = k % 2 == 1
        seq.plan = InterceptionPlan(target, 100.0, rush=rush)
        vx, vy = seq.tick(0.0, pos, CENTRED)
        speed = math.hypot(vx, vy)
        assert speed <= vmax + 1e-12
        # Clamped target: inside the goalie's box (not the whole field).
        tx = min(max(target[0], x_lo), x_hi)
        ty = min(max(target[1], y_lo), y_hi)
        d = math.hypot(tx - pos[0], ty - pos[1])
        if not rush:
            assert speed <= BRAKE_MARGIN * math.sqrt(2 * a * d) + 1e-12  # can still stop in time
        # Towards an edge of the box no faster than can be shed before it (rush or not).
        edge = {
            "right": BRAKE_MARGIN * math.sqrt(2 * a * (x_hi - pos[0])),
            "left": BRAKE_MARGIN * math.sqrt(2 * a * (pos[0] - x_lo)),
            "up": BRAKE_MARGIN * math.sqrt(2 * a * (y_hi - pos[1])),
            "down": BRAKE_MARGIN * math.sqrt(2 * a * (pos[1] - y_lo)),
        }
        if vx > 0:
            assert vx <= edge["right"] + 1e-12
        if vx < 0:
            assert -vx <= edge["left"] + 1e-12
        if vy > 0:
            assert vy <= edge["up"] + 1e-12
        if vy < 0:
            assert -vy <= edge["down"] + 1e-12
        if d > 1e-3:
            assert vx * (tx - pos[0]) + vy * (ty - pos[1]) >= 0  # never away from the target
        if rush and d > 1e-3:
            # A rush does not brake for the target: full speed towards it, unless an edge caps
            # a component.
            ux, uy = (tx - pos[0]) / d * vmax, (ty - pos[1]) / d * vmax
            caps_x = edge["right"] if ux > 0 else edge["left"]
            caps_y = edge["up"] if uy > 0 else edge["down"]
            if abs(ux) <= caps_x and abs(uy) <= caps_y:
                assert (vx, vy) == pytest.approx((ux, uy), abs=1e-12)
                rushed_full += d < vmax * vmax / (2 * a)  # where a braking goalie would slow
    assert rushed_full >= 5


def test_a_rush_plan_drives_through_its_target_without_braking():
    seq = Sequencer(W)
    pos, target = (1.0, 1.0), (1.2, 1.0)  # 0.2 m away: braking would ask for < 1.2 m/s
    seq.plan = InterceptionPlan(target, 100.0)
    braking = seq.tick(0.0, pos, CENTRED)
    seq.plan = InterceptionPlan(target, 100.0, rush=True)
    rushing = seq.tick(0.0, pos, CENTRED)
    assert braking == pytest.approx((BRAKE_MARGIN * math.sqrt(2 * W.robot_max_acceleration * 0.2), 0.0))
    assert rushing == (W.robot_max_speed, 0.0)


def test_at_the_target_the_goalie_stands_still():
    seq = Sequencer(W)
    assert seq.tick(0.0, GUARD, CENTRED) == (0.0, 0.0)
    ball = (1.0, 3.0)
    assert seq.tick(0.0, seq.shadow(ball), ball) == (0.0, 0.0)
    seq.plan = InterceptionPlan((3.0, 1.0), 100.0)
    assert seq.tick(0.0, (3.0, 1.0), CENTRED) == (0.0, 0.0)


# -- in a trial ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def processes():
    return build_processes(CFG)


def shadowing_only(result) -> np.ndarray:
    """The trial's scene replayed with a goalie that is never handed a plan (the same tick loop as
    run_trial's recording one), up to its first touch or end: per-step trajectory rows."""
    world = World(W, result.scenario)
    seq = Sequencer(W)
    tick = round(W.control_period / W.dt)
    rows: list[tuple[float, ...]] = []
    track: list = []
    while not world.done:
        world.mark(track)
        p, b = world.robot.position, world.ball.position
        world.drive(seq.tick(world.t, (p.x, p.y), (b.x, b.y)))
        world.advance_recording(tick, rows)
    return np.array(rows)


@pytest.mark.parametrize("process, budget", [("binary", 10.0), ("qualitative", 30.0), ("quantitative", 100.0)])
def test_in_a_trial_plans_take_effect_their_modelled_time_after_each_cycle_starts(processes, process, budget):
    cycle = CFG.processes.cycle_period
    adopted = 0
    for i in range(15):
        result = run_trial(CFG, seeding.trial_seed(51, 0, i), FixedSelector(process, budget), processes,
                           record_trajectory=True)
        for report in result.plans:
            started = report.adopted_at - budget / 1000.0
            assert started / cycle == pytest.approx(round(started / cycle), abs=1e-6), report
            adopted += 1
        rows = np.array(result.trajectory)
        alone = shadowing_only(result)
        if result.plans:
            # Before the first plan takes effect the goalie does exactly what it does with no
            # plan at all (shadowing the ball): bit-identical steps ...
            k = int(round(result.plans[0].adopted_at / W.dt))
            assert np.array_equal(rows[:k], alone[:k])
            # ... and the plan changes the drive on the very first step after it takes effect.
            assert np.abs(rows[k, 7:9] - alone[k, 7:9]).max() > 1e-6
        else:
            # Never handed a plan: the shadowing goalie throughout, up to its touch or the end.
            assert np.array_equal(rows[: len(alone)], alone)
    assert adopted >= 10
