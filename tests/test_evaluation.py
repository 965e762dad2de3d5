"""Evaluation (Figure 3's box): what a cycle's arm is scored on, the plan measure especially.

The plan measure (issue 26) scores what an arm made the goalie do: how far the goalie,
heading for the plan in force until the arm's plan takes effect and for the arm's target after,
misses the actual ball over the window. The claims below are the measure's definition.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delibctl import evaluation
from delibctl.config import DEFAULT
from delibctl.deliberation.base import Deliberation, InterceptionPlan, meeting_box
from delibctl.sequencing import Intent, Sequencer
from delibctl.world.field import contact_radius, guard_position

W = DEFAULT.world
GUARD = guard_position(W)
TICK = W.control_period
AT_REST = (GUARD, (0.0, 0.0))


def straight(start, velocity, seconds=2.0):
    """Rows (s, x, y) of a ball moving at constant velocity, every control tick."""
    n = int(round(seconds / TICK))
    return evaluation.path_rows([(start[0] + velocity[0] * k * TICK, start[1] + velocity[1] * k * TICK)
                                 for k in range(n + 1)], TICK)


# A 7 m/s ball straight down the field 0.5 m beside the guard position: at the guard line
# about 0.55 s in, so a goalie heading there at once is in time, one that waits 0.4 s is not.
SHOT = straight((GUARD[0] + 0.5, 4.3), (0.0, -7.0))
MEET = (GUARD[0] + 0.5, GUARD[1])


def test_a_plan_that_puts_the_goalie_on_the_balls_path_in_time_scores_zero():
    assert evaluation.plan_miss(GUARD, (MEET, 0.01), AT_REST, SHOT, W) == 0.0


def test_the_same_plan_too_late_scores_by_how_far_the_goalie_is_from_the_ball():
    late = evaluation.plan_miss(GUARD, (MEET, 0.45), AT_REST, SHOT, W)
    later = evaluation.plan_miss(GUARD, (MEET, 0.55), AT_REST, SHOT, W)
    assert 0.0 < late < later <= 0.5 - contact_radius(W) + 1e-9  # never worse than standing still


def test_during_the_delay_the_goalie_keeps_heading_for_the_plan_in_force():
    """A slow deliberation costs nothing when the plan in force was already right."""
    assert evaluation.plan_miss(MEET, (MEET, 0.45), AT_REST, SHOT, W) == 0.0
    assert evaluation.plan_miss(GUARD, (MEET, 0.45), AT_REST, SHOT, W) > 0.0


def test_a_wrong_target_scores_its_miss_and_a_ball_out_of_touch_scores_zero_for_every_arm():
    wrong = (GUARD[0] - 0.8, GUARD[1])
    assert evaluation.plan_miss(GUARD, (wrong, 0.01), AT_REST, SHOT, W) > 0.3
    far = straight((0.3, 4.5), (0.0, 0.5))  # rolling away, nowhere near the goalie's box
    x_lo, x_hi, y_lo, y_hi = meeting_box(W)
    assert not ((far[:, 1] >= x_lo) & (far[:, 1] <= x_hi) & (far[:, 2] >= y_lo) & (far[:, 2] <= y_hi)).any()
    assert evaluation.plan_miss(GUARD, (wrong, 0.01), AT_REST, far, W) == 0.0


def test_the_drive_model_keeps_to_the_goalies_speed_and_acceleration():
    px, py, vx, vy = GUARD[0], GUARD[1], 0.0, 0.0
    speeds = []
    for _ in range(300):  # 3 s: enough to cover 1.5 m and brake
        nx, ny, nvx, nvy = evaluation._drive(px, py, vx, vy, 3.5, GUARD[1], TICK, W.robot_max_speed,
                                              W.robot_max_acceleration)
        assert math.hypot(nvx - vx, nvy - vy) <= W.robot_max_acceleration * TICK + 1e-9
        px, py, vx, vy = nx, ny, nvx, nvy
        speeds.append(math.hypot(vx, vy))
    assert max(speeds) <= W.robot_max_speed + 1e-9 and max(speeds) > 0.9 * W.robot_max_speed
    assert px == pytest.approx(3.5, abs=0.02) and speeds[-1] < 0.05  # braked to a stop at the target


def _deliberation(plan, conclusive=True, ms=40.0):
    return Deliberation("qualitative", ms, (0.0, 0.0), (), 0, ms, plan, None, conclusive)  # type: ignore[arg-type]


def test_an_arm_is_scored_by_what_the_sequencing_layer_would_make_of_it():
    seq = Sequencer(W)
    ball = (1.0, 3.0)
    shadow = seq._clamp(seq.shadow(ball))
    planned = _deliberation(InterceptionPlan((3.0, 1.0), 2.0), ms=70.0)
    # Its plan, once its modelled time has passed.
    assert seq.intent(planned, 0.0, ball) == Intent((3.0, 1.0), pytest.approx(0.07))
    # No plan and nothing in force: the shadow (after its delay if conclusive: "no threat").
    assert seq.intent(_deliberation(None, conclusive=True), 0.0, ball) == Intent(shadow, pytest.approx(0.04))
    assert seq.intent(_deliberation(None, conclusive=False), 0.0, ball) == Intent(shadow, 0.0)
    assert seq.held(ball) == shadow
    # "Cannot tell" leaves the plan in force: that is what it is scored on.
    seq.submit(InterceptionPlan((2.5, 1.0), 3.0), 0.0)
    seq.tick(0.0, GUARD, ball)
    assert seq.intent(_deliberation(None, conclusive=False), 0.2, ball) == Intent((2.5, 1.0), 0.0)
    assert seq.held(ball) == (2.5, 1.0)


def test_path_rows_are_the_positions_a_tick_apart():
    rows = evaluation.path_rows([(1.0, 2.0), (1.5, 2.5)], 0.01)
    assert np.array_equal(rows, np.array([[0.0, 1.0, 2.0], [0.01, 1.5, 2.5]]))
