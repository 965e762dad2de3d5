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


def plan_miss_one_arm_at_a_time(held, intent, robot, path, w):
    """The plan measure as it was computed before it was batched (kept here as the reference):
    one arm, every tick of the window, the goalie heading for ``held`` until the arm's start."""
    x_lo, x_hi, y_lo, y_hi = meeting_box(w)
    ts, xs, ys = path[:, 0], path[:, 1], path[:, 2]
    inside = np.flatnonzero((xs >= x_lo) & (xs <= x_hi) & (ys >= y_lo) & (ys <= y_hi))
    if not len(inside):
        return 0.0
    contact, vmax, amax = contact_radius(w), w.robot_max_speed, w.robot_max_acceleration
    (px, py), (vx, vy) = robot
    (tx, ty), start = intent
    best = math.inf
    last = int(inside[-1])
    for k in range(last + 1):
        if k in set(inside.tolist()):
            gap = math.hypot(px - xs[k], py - ys[k])
            if gap < best:
                best = gap
                if best <= contact:
                    return 0.0
        if k < last:
            gx, gy = held if ts[k] < start - 1e-9 else (tx, ty)
            px, py, vx, vy = evaluation._drive(px, py, vx, vy, gx, gy, ts[k + 1] - ts[k], vmax, amax)
    return best - contact


def cycles_of_a_trial():
    """(held, intents, robot, path) of every cycle a default training trial scores: real arms,
    with the target in force, plans that change it, late and early starts and touches."""
    from delibctl import trial as trial_module
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.deliberation import build_processes
    from delibctl.experiments.runs import TRAIN_STREAM, RunPlan, make_selector

    seen = []
    batched = evaluation.plan_misses

    def record(held, intents, robot, path, w):
        seen.append((held, list(intents), robot, path))
        return batched(held, intents, robot, path, w)

    processes = build_processes(DEFAULT)
    plan = RunPlan(kind="train", selector="quantitative", seed=7, stream=TRAIN_STREAM, trials=3)
    evaluation.plan_misses = record
    try:
        for i in range(3):
            trial_module.run_trial(DEFAULT, plan.seed_of(i), make_selector(plan, DEFAULT, processes, ProfileTable()),
                                   processes, score_all_arms=True)
    finally:
        evaluation.plan_misses = batched
    return seen


def test_every_arm_of_a_cycle_scores_bit_for_bit_what_it_scores_alone():
    """The batched measure shares the goalie's run towards the target in force between the
    arms of a cycle; it must give every arm the very float the one-arm loop gives."""
    cycles = cycles_of_a_trial()
    assert len(cycles) > 20 and sum(len(c[1]) for c in cycles) > 200
    scores = []
    for held, intents, robot, path in cycles:
        batch = evaluation.plan_misses(held, intents, robot, path, W)
        alone = [plan_miss_one_arm_at_a_time(held, i, robot, path, W) for i in intents]
        assert batch == alone
        scores += batch
    # The cycles cover what the sharing has to get right: arms that touch, arms that miss.
    assert 0.0 in scores and any(s > 0.05 for s in scores)


@pytest.mark.parametrize("robot", [AT_REST, ((GUARD[0] - 0.3, GUARD[1]), (0.8, 0.0))])
def test_arms_switching_before_during_and_after_the_window_score_as_alone(robot):
    """Starts at every point of the window, past it, targets equal to the one in force, and a
    goalie that comes to rest on its target: each arm as the one-arm loop scores it."""
    rng = np.random.default_rng(5)
    x_lo, x_hi, y_lo, y_hi = meeting_box(W)
    for path in (SHOT, straight((GUARD[0] - 0.7, 4.0), (0.4, -3.0)), straight((0.3, 4.5), (0.0, 0.5))):
        for held in (GUARD, MEET, (GUARD[0] - 0.6, GUARD[1])):
            intents = [(held, float(s)) for s in (0.0, 0.3, 5.0)]
            intents += [((float(rng.uniform(x_lo, x_hi)), float(rng.uniform(y_lo, y_hi))), float(s))
                        for s in rng.uniform(0.0, 2.5, size=12)]
            intents += [(MEET, 0.0), (MEET, TICK * 7), (MEET, TICK * 7)]  # ties: two arms on one switch tick
            batch = evaluation.plan_misses(held, intents, robot, path, W)
            assert batch == [plan_miss_one_arm_at_a_time(held, i, robot, path, W) for i in intents]
