"""The sequencing layer (Figure 3): plans take effect after their modelled compute time and are
realised within the goalie's limits."""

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
from delibctl.world.layout import guard_position

CFG = DEFAULT
W = CFG.world
GUARD = guard_position(W)
TICK = W.control_period


def heading(v: tuple[float, float]) -> tuple[float, float]:
    n = math.hypot(*v)
    return (v[0] / n, v[1] / n)


def test_a_plan_takes_effect_only_after_its_compute_time():
    seq = Sequencer(W)
    plan = InterceptionPlan((3.0, 1.0), 1.5)
    seq.submit(plan, effective_at=0.07)
    for k in range(7):  # 0.00 .. 0.06 s: still the old behaviour (guard, and it is there)
        assert seq.tick(k * TICK, GUARD) == (0.0, 0.0)
        assert seq.plan is None
    v = seq.tick(0.07, GUARD)
    assert seq.plan == plan
    assert heading(v) == pytest.approx(heading((3.0 - GUARD[0], 1.0 - GUARD[1])))


def test_the_current_plan_runs_until_the_next_takes_effect():
    seq = Sequencer(W)
    first, second = InterceptionPlan((3.0, 1.0), 2.0), InterceptionPlan((1.0, 1.0), 2.0)
    seq.submit(first, 0.0)
    seq.tick(0.0, GUARD)
    seq.submit(second, 0.3)
    for t in (0.1, 0.2, 0.29):
        assert seq.tick(t, GUARD)[0] > 0  # still heading right, for the first plan
    assert seq.tick(0.3, GUARD)[0] < 0  # now left
    assert [r.target for r in seq.reports] == [(3.0, 1.0)]
    assert seq.reports[0].adopted_at == 0.0


def test_a_later_submission_replaces_a_pending_one():
    seq = Sequencer(W)
    seq.submit(InterceptionPlan((3.0, 1.0), 2.0), 0.1)
    seq.submit(InterceptionPlan((1.0, 1.0), 2.0), 0.2)
    assert seq.tick(0.15, GUARD) == (0.0, 0.0)
    assert seq.tick(0.2, GUARD)[0] < 0


def test_an_inconclusive_deliberation_keeps_the_plan_and_a_conclusive_no_plan_drops_it():
    seq = Sequencer(W)
    plan = InterceptionPlan((3.0, 1.0), 2.0)
    seq.submit(plan, 0.0)
    seq.tick(0.0, GUARD)
    seq.submit(None, 0.1, conclusive=False)  # "cannot tell": keep going
    seq.tick(0.1, GUARD)
    assert seq.plan == plan
    seq.submit(None, 0.2, conclusive=True)  # "no threat": back to guard
    seq.tick(0.2, (3.0, 1.0))
    assert seq.plan is None
    v = seq.tick(0.21, (3.0, 1.0))
    assert heading(v) == pytest.approx(heading((GUARD[0] - 3.0, GUARD[1] - 1.0)))


def test_a_plan_is_spent_after_the_ball_has_passed_and_reports_whether_it_was_reached():
    seq = Sequencer(W)
    plan = InterceptionPlan((2.5, 0.8), 0.5)
    seq.submit(plan, 0.0)
    seq.tick(0.0, GUARD)
    seq.tick(0.3, (2.5, 0.8 + W.robot_radius / 4))  # close enough: reached
    seq.tick(0.5 + TICK, (2.5, 0.8))
    assert seq.plan == plan  # not yet past ball_time + one tick
    seq.tick(0.5 + 2 * TICK + 1e-6, (2.5, 0.8))
    assert seq.plan is None
    (report,) = seq.reports
    assert (report.target, report.adopted_at, report.ball_time, report.reached_at) == ((2.5, 0.8), 0.0, 0.5, 0.3)
    seq.finish()
    assert len(seq.reports) == 1  # nothing open to close


def test_finish_closes_an_open_plan_unreached():
    seq = Sequencer(W)
    seq.submit(InterceptionPlan((3.5, 1.5), 3.0), 0.0)
    seq.tick(0.0, GUARD)
    seq.finish()
    (report,) = seq.reports
    assert report.reached_at is None and seq.plan is None


def test_commands_respect_speed_braking_and_the_field():
    seq = Sequencer(W)
    a, vmax, r = W.robot_max_acceleration, W.robot_max_speed, W.robot_radius
    rng = seeding.rng(5, 5)
    for _ in range(500):
        target = (float(rng.uniform(-1, 5)), float(rng.uniform(-1, 6)))  # even off the field
        pos = (float(rng.uniform(r, W.field_width - r)), float(rng.uniform(W.goal_depth + r, W.field_length - r)))
        seq.plan = InterceptionPlan(target, 100.0)
        vx, vy = seq.tick(0.0, pos)
        speed = math.hypot(vx, vy)
        assert speed <= vmax + 1e-12
        # Clamped target: inside the field by a radius, in front of the goal area.
        tx = min(max(target[0], r), W.field_width - r)
        ty = min(max(target[1], W.goal_depth + r), W.field_length - r)
        d = math.hypot(tx - pos[0], ty - pos[1])
        assert speed <= BRAKE_MARGIN * math.sqrt(2 * a * d) + 1e-12  # can still stop in time
        # Towards an edge no faster than can be shed before it.
        if vx > 0:
            assert vx <= BRAKE_MARGIN * math.sqrt(2 * a * (W.field_width - r - pos[0])) + 1e-12
        if vx < 0:
            assert -vx <= BRAKE_MARGIN * math.sqrt(2 * a * (pos[0] - r)) + 1e-12
        if vy < 0:
            assert -vy <= BRAKE_MARGIN * math.sqrt(2 * a * (pos[1] - W.goal_depth - r)) + 1e-12
        if d > 1e-3:
            assert vx * (tx - pos[0]) + vy * (ty - pos[1]) >= 0  # never away from the target


def test_at_the_target_the_goalie_stands_still():
    seq = Sequencer(W)
    assert seq.tick(0.0, GUARD) == (0.0, 0.0)
    seq.plan = InterceptionPlan((3.0, 1.0), 100.0)
    assert seq.tick(0.0, (3.0, 1.0)) == (0.0, 0.0)


# -- in a trial ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def processes():
    return build_processes(CFG)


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
        if result.plans:
            # Before the first plan takes effect the goalie has not moved from its guard.
            first = result.plans[0].adopted_at
            rows = np.array(result.trajectory)
            before = rows[rows[:, 0] <= first + 1e-9]
            assert np.all(before[:, 7:9] == 0.0)
            assert np.all(before[:, 5:7] == GUARD)
            after = rows[rows[:, 0] > first + 1e-9]
            assert len(after) == 0 or np.abs(after[:, 7:9]).max() > 0
    assert adopted >= 10
