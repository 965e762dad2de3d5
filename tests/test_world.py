"""The simulated world of section IV: field, ball, players, goalie, and the trial loop's physics.

Each test states one claim of the paper (or of docs/decisions.md) about the world and measures
it from what the simulator actually did (per-step trajectories), not from what it says it did.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.selectors import (
    Coordinator,
    FixedSelector,
    OracleSelector,
    PerfectSelector,
    RandomSelector,
    SelectionRule,
)
from delibctl.deliberation import build_processes
from delibctl.trial import TrialResult, run_trial
from delibctl.world import ceiling
from delibctl.world.forecast import Forecast, after_touch, forecast, touch_watch
from delibctl.world.forecast import continued as forecast_continued
from delibctl.world.field import (
    Scenario,
    contact_radius,
    draw_scenario,
    goal_rect,
    goalie_box,
    guard_position,
    place_players,
)
from delibctl.world.simulator import OUTCOMES, World

CFG = DEFAULT
W = CFG.world
ROOT = Path(__file__).resolve().parents[1]

# Trajectory columns (World.advance_recording / run_trial(record_trajectory=True)).
T, BX, BY, BVX, BVY, RX, RY, RVX, RVY = range(9)
CONFIRM_STEPS = round(W.confirm_s / W.dt)


def truth_reachable(truth: Forecast) -> bool:
    """The reachability ceiling of a robot-free path, as the trial computes it."""
    return ceiling.reachable(truth.positions, truth.tick, W, truth.contacts, truth.end_time)


def first_touch(result: TrialResult) -> int | None:
    """The step of the ball's first contact with the goalie (None: never touched)."""
    return next((e.step for e in result.events if e.kind == "robot"), None)


@pytest.fixture(scope="module")
def processes():
    return build_processes(CFG)


@pytest.fixture(scope="module")
def arms(processes):
    return tuple((name, b) for name, p in processes.items() for b in p.budgets_ms)


def selectors(arms):
    """One of every kind of selector the study runs (stateless, so trials are independent)."""
    table = ProfileTable()
    for i, (d, t) in enumerate(arms):
        table.learn(0, d, t, 0.05 * (i + 1), 0.1)
    return [
        FixedSelector("quantitative", 100.0),
        FixedSelector("binary", 10.0),
        RandomSelector(arms),
        PerfectSelector(),
        OracleSelector(arms),
        Coordinator(table, arms, SelectionRule(), default=("quantitative", 100.0)),
    ]


def record(world: World, max_steps: int) -> np.ndarray:
    rows: list[tuple[float, ...]] = []
    while not world.done and len(rows) < max_steps:
        world.advance_recording(min(100, max_steps - len(rows)), rows)
    return np.array(rows)


def without_wall_time(result: TrialResult) -> TrialResult:
    """The result with real compute times zeroed: everything else must be reproducible."""
    return dataclasses.replace(
        result,
        cycles=tuple(dataclasses.replace(c, wall_ms=0.0) for c in result.cycles),
        samples=tuple(dataclasses.replace(s, wall_ms=0.0) for s in result.samples),
    )


# -- restitution (section IV: "a coefficient of restitution of 0.9") --------------------------


def bounce_ratio(rows: np.ndarray, normal: tuple[float, float]) -> tuple[float, int]:
    """Outgoing / incoming normal speed of the ball's first bounce, read off the trajectory."""
    vn = rows[:, BVX] * normal[0] + rows[:, BVY] * normal[1]
    assert vn[0] < 0, "the ball must start moving into the obstacle"
    flip = int(np.argmax(vn > 0))
    assert flip > 0, "no bounce recorded"
    return float(vn[flip] / -vn[flip - 1]), flip


HEAD_ON = {
    # name: (scenario, normal out of the obstacle, what it is, World keyword arguments)
    "far wall": (Scenario(0, (), (2.0, 4.0), (0.0, 7.0)), (0.0, -1.0), "wall", {}),
    "side wall": (Scenario(0, (), (3.0, 2.5), (6.5, 0.0)), (-1.0, 0.0), "wall", {}),
    "player": (Scenario(0, ((2.0, 3.0),), (2.0, 4.5), (0.0, -7.5)), (0.0, 1.0), "player", {}),
    # The goalie rests at its guard position (2.0, 0.45); the touch must not end the trial.
    "goalie": (Scenario(0, (), (2.0, 2.5), (0.0, -7.0)), (0.0, 1.0), "robot", {"end_on_touch": False}),
}


@pytest.mark.parametrize("name", list(HEAD_ON))
def test_restitution_is_0_9_head_on(name):
    scenario, normal, kind, kwargs = HEAD_ON[name]
    world = World(W, scenario, **kwargs)
    rows = record(world, 1500)
    ratio, flip = bounce_ratio(rows, normal)
    assert W.restitution == 0.9
    assert ratio == pytest.approx(0.9, rel=0.01), f"{name}: rebound ratio {ratio:.4f}"
    # The bounce is straight back: no sideways velocity appears.
    tangent = (-normal[1], normal[0])
    vt = rows[flip, BVX] * tangent[0] + rows[flip, BVY] * tangent[1]
    assert abs(vt) < 1e-9
    # The world's own collision record agrees with the trajectory, including the step.
    event = world.events[0]
    assert event.kind == kind
    assert event.step == flip
    assert event.normal == pytest.approx(normal, abs=1e-9)
    assert event.velocity_before == pytest.approx(tuple(rows[flip - 1, BVX:BVY + 1]), abs=1e-12)
    assert event.velocity_after == pytest.approx(tuple(rows[flip, BVX:BVY + 1]), abs=1e-12)


def test_resting_goalie_is_not_moved_away_by_a_bounce():
    scenario, _, _, kwargs = HEAD_ON["goalie"]
    world = World(W, scenario, **kwargs)
    rows = record(world, 1500)
    assert world.outcome != "intercepted"  # end_on_touch=False: the touch does not end the trial
    guard = guard_position(W)
    moved = np.hypot(rows[:, RX] - guard[0], rows[:, RY] - guard[1]).max()
    assert moved < 1e-4  # a 100 kg motor-held base barely notices a 46 g ball


def test_touching_the_goalie_ends_the_trial_as_intercepted():
    scenario = HEAD_ON["goalie"][0]
    world = World(W, scenario)
    rows = record(world, 1500)
    assert world.outcome == "intercepted"
    (event,) = world.events
    assert event.kind == "robot" and event.step == len(rows) - 1  # ended on the contact step


def test_a_touch_is_confirmed_only_if_no_goal_follows_within_the_window():
    # Head on: the ball bounces back up the field; the window passes without a goal.
    world = World(W, HEAD_ON["goalie"][0])
    rows = record(world, 1500)
    touch = len(rows)
    assert world.outcome == "intercepted"
    assert world.confirm(CONFIRM_STEPS) == "intercepted"
    assert world.steps == touch + CONFIRM_STEPS  # the whole window ran
    assert all(e.kind != "goal" for e in world.events)
    # A glancing touch that deflects the ball into the goal is a goal conceded.
    world = World(W, Scenario(0, (), (2.115, 1.5), (0.0, -3.0)))
    rows = record(world, 1500)
    touch = len(rows)
    assert world.outcome == "intercepted" and world.events[-1].kind == "robot"
    assert world.confirm(CONFIRM_STEPS) == "goal"
    kinds = [e.kind for e in world.events]
    assert kinds[0] == "robot" and kinds[-1] == "goal"
    goal_step = world.events[-1].step
    assert touch <= goal_step < touch + CONFIRM_STEPS and world.steps == goal_step + 1
    # The same deflection with a window that closes before the ball gets there: intercepted.
    world = World(W, Scenario(0, (), (2.115, 1.5), (0.0, -3.0)))
    record(world, 1500)
    short = (goal_step - touch) // 2
    assert world.confirm(short) == "intercepted" and world.steps == touch + short
    assert all(e.kind != "goal" for e in world.events)
    # Confirming what was not a touch changes nothing.
    world = World(W, Scenario(0, (), (2.0, 4.3), (0.0, -1.0)))
    record(world, 20000)
    assert world.outcome == "stopped" and world.confirm(CONFIRM_STEPS) == "stopped"


def test_mark_and_the_controlled_advance_track_the_ball_at_every_tick():
    tick = round(W.control_period / W.dt)
    scenario = Scenario(0, (), (1.0, 4.0), (1.0, -6.0))
    fast, slow = World(W, scenario), World(W, scenario)
    seen: list = []
    track_fast: list = []
    track_slow: list = []
    rows: list = []

    def control(t, robot, ball, velocity):
        seen.append((t, tuple(ball)))
        return (0.5, 0.0)

    fast.advance_controlled(300, tick, control, track_fast)
    while slow.steps < 300:
        slow.mark(track_slow)
        slow.drive((0.5, 0.0))
        slow.advance_recording(tick, rows)
    assert len(track_fast) == len(track_slow) == 300 // tick
    assert [tuple(p) for p in track_fast] == [tuple(p) for p in track_slow]
    assert track_slow[0] == scenario.ball_position
    # track[i] is the ball at i * tick, and control saw that same position at that time.
    for i in range(1, len(track_slow)):
        assert tuple(track_slow[i]) == (rows[i * tick - 1][BX], rows[i * tick - 1][BY])
    assert [t for t, _ in seen] == pytest.approx([i * W.control_period for i in range(len(seen))])
    assert [b for _, b in seen] == [tuple(p) for p in track_fast]


# -- no tunnelling ---------------------------------------------------------------------------


def random_throw(rng: np.random.Generator, speed: float) -> Scenario:
    """A ball thrown anywhere, in any direction, at ``speed``, among randomly placed players."""
    start = (float(rng.uniform(0.3, W.field_width - 0.3)), float(rng.uniform(0.6, W.field_length - 0.3)))
    if rng.random() < 0.25:  # straight at a corner: the hardest case for a thin wall
        cx, cy = (W.field_width if rng.random() < 0.5 else 0.0), W.field_length
        heading = math.atan2(cy - start[1], cx - start[0])
    else:
        heading = float(rng.uniform(-math.pi, math.pi))
    players = place_players(W, rng, start)
    return Scenario(-1, players, start, (speed * math.cos(heading), speed * math.sin(heading)))


def check_no_tunnelling(trials: int, seed: int) -> None:
    rng = seeding.rng(seed, 99)
    collisions = 0
    for _ in range(trials):
        world = World(W, random_throw(rng, W.speed_max), with_robot=False)
        rows = record(world, 4000)
        collisions += sum(e.kind == "wall" for e in world.events)
        x, y = rows[:, BX], rows[:, BY]
        assert x.min() >= 0.0 and x.max() <= W.field_width, (x.min(), x.max())
        assert y.min() >= 0.0 and y.max() <= W.field_length, (y.min(), y.max())
        # Penetration is at most a small fraction of the ball's radius.
        r = W.ball_radius
        assert x.min() > r / 2 and x.max() < W.field_width - r / 2
        assert y.min() > r / 2 and y.max() < W.field_length - r / 2
    assert collisions > trials  # the throws really did hit walls, many times


def test_no_tunnelling_at_8_m_per_s():
    check_no_tunnelling(120, seed=3)


@pytest.mark.slow
def test_no_tunnelling_at_8_m_per_s_many():
    check_no_tunnelling(2000, seed=4)


# -- the goalie's limits ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def goalie_trials(processes, arms):
    """(selector name, result with its per-step trajectory) for 8 trials of every selector."""
    return [
        (selector.name, run_trial(CFG, 100 + i, selector, processes, record_trajectory=True))
        for selector in selectors(arms)
        for i in range(8)
    ]


def test_goalie_respects_speed_and_acceleration_limits_and_stays_on_the_field(goalie_trials):
    dt = W.dt
    r = W.robot_radius
    moved = touched = 0
    for name, result in goalie_trials:
        rows = np.array(result.trajectory)
        assert len(rows) == result.steps
        assert np.allclose(rows[:, T], dt * np.arange(1, len(rows) + 1), rtol=0, atol=1e-9)
        # After the first touch the trial runs on for the confirmation window (the goalie told
        # to stop), unless a goal or the ball's stop ends it sooner.
        touch = first_touch(result)
        if touch is not None:
            assert result.touched
            assert len(rows) - 1 <= touch + CONFIRM_STEPS
            if result.outcome == "intercepted" and all(e.kind != "goal" for e in result.events):
                stopped = math.hypot(rows[-1, BVX], rows[-1, BVY]) < W.stop_speed
                assert stopped or len(rows) - 1 == touch + CONFIRM_STEPS
        v = rows[:, RVX:RVY + 1]
        speed = np.hypot(v[:, 0], v[:, 1])
        dv = np.diff(np.vstack([[0.0, 0.0], v]), axis=0)  # starts at rest
        accel = np.hypot(dv[:, 0], dv[:, 1]) / dt
        # A step in which the ball strikes the goalie carries the ball's impulse, not the
        # drive's: steps that end with the two in contact are left out of the acceleration.
        gap = np.hypot(rows[:, BX] - rows[:, RX], rows[:, BY] - rows[:, RY])
        free = gap > contact_radius(W) + 1e-3
        if touch is not None:
            assert not free[touch]
        assert speed.max() <= W.robot_max_speed + 1e-9, (name, speed.max())
        assert accel[free].max() <= W.robot_max_acceleration + 1e-6, (name, accel[free].max())
        # On the field: the centre never closer to an edge than the body's radius (up to the
        # sub-millimetre overshoot of a 10 ms control tick), and the body never in the goal
        # area, the confirmation window included (the box it is meant to keep to: below).
        x, y = rows[:, RX], rows[:, RY]
        slack = 0.002
        assert x.min() >= r - slack and x.max() <= W.field_width - r + slack
        assert y.min() >= r - slack and y.max() <= W.field_length - r + slack
        gx0, gy0, gx1, gy1 = goal_rect(W)
        into_goal = np.hypot(np.maximum.reduce([gx0 - x, np.zeros_like(x), x - gx1]),
                             np.maximum.reduce([gy0 - y, np.zeros_like(y), y - gy1]))
        assert into_goal.min() >= r - slack, (name, into_goal.min())
        moved += speed.max() > 1.0
        touched += touch is not None
    assert moved >= 10  # the goalie did run at speed in many of these trials
    assert touched >= 5  # and the confirmation window was exercised


def test_goalie_stays_in_its_box(goalie_trials):
    """The sequencing layer confines the goalie to ``goalie_box``: the defence band in front of
    the goal area, a radius from the side walls (up to the sub-millimetre overshoot of a 10 ms
    control tick)."""
    x_lo, x_hi, y_lo, y_hi = goalie_box(W)
    r = W.robot_radius
    assert (x_lo, x_hi, y_lo, y_hi) == (r, W.field_width - r, W.goal_depth + r, W.goal_depth + W.defence_band)
    slack = 0.002
    near_top = 0
    outside = []
    for name, result in goalie_trials:
        rows = np.array(result.trajectory)
        x, y = rows[:, RX], rows[:, RY]
        near_top += y.max() > y_hi - 0.05
        inside = x.min() >= x_lo - slack and x.max() <= x_hi + slack
        inside = inside and y.min() >= y_lo - slack and y.max() <= y_hi + slack
        if not inside:
            outside.append((name, result.seed, round(float(x.min()), 4), round(float(x.max()), 4),
                            round(float(y.min()), 4), round(float(y.max()), 4)))
    assert near_top >= 3  # the goalie did work at the band's far edge
    assert not outside, outside


# -- reproducibility -------------------------------------------------------------------------


def test_same_seed_gives_identical_trajectory_and_result(processes, arms):
    for selector in selectors(arms):
        seed = seeding.trial_seed(7, 0, 3)
        a = run_trial(CFG, seed, selector, processes, record_trajectory=True)
        b = run_trial(CFG, seed, selector, processes, record_trajectory=True)
        assert a.trajectory == b.trajectory  # bit-identical floats
        assert without_wall_time(a) == without_wall_time(b)
        assert a.scenario == b.scenario


def test_different_seeds_give_different_trials(processes):
    selector = FixedSelector("quantitative", 100.0)
    a = run_trial(CFG, seeding.trial_seed(7, 0, 0), selector, processes)
    b = run_trial(CFG, seeding.trial_seed(7, 0, 1), selector, processes)
    assert a.scenario != b.scenario


def test_trial_seeds_are_distinct_per_run_and_trial():
    seeds = {seeding.trial_seed(1, run, trial) for run in range(5) for trial in range(200)}
    assert len(seeds) == 1000
    assert all(0 <= s < 2**63 for s in seeds)
    assert seeding.trial_seed(1, 2, 3) == seeding.trial_seed(1, 2, 3)
    assert seeding.trial_seed(1, 2, 3) != seeding.trial_seed(2, 2, 3)


def _digest(result: TrialResult) -> str:
    return hashlib.sha256(repr((result.outcome, result.steps, result.trajectory)).encode()).hexdigest()


REPLAY = """
import sys, hashlib
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import RandomSelector
from delibctl.deliberation import build_processes
from delibctl.trial import run_trial
from delibctl import seeding
procs = build_processes(DEFAULT)
arms = tuple((n, b) for n, p in procs.items() for b in p.budgets_ms)
r = run_trial(DEFAULT, seeding.trial_seed(11, 2, int(sys.argv[1])), RandomSelector(arms), procs,
              record_trajectory=True)
print(hashlib.sha256(repr((r.outcome, r.steps, r.trajectory)).encode()).hexdigest())
"""


def test_trial_i_of_a_run_replays_alone(processes, arms):
    """Trial i of run 2 depends on nothing but its seed: not on the trials before it, nor on
    the process it runs in."""
    selector = RandomSelector(arms)  # draws its choices from the trial's own stream
    run = [run_trial(CFG, seeding.trial_seed(11, 2, i), selector, processes, record_trajectory=True)
           for i in range(6)]
    fresh = build_processes(CFG)
    alone = run_trial(CFG, seeding.trial_seed(11, 2, 4), RandomSelector(arms), fresh, record_trajectory=True)
    assert without_wall_time(alone) == without_wall_time(run[4])
    out = subprocess.run(
        [sys.executable, "-c", REPLAY, "4"], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120,
        env={"PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "12345", "PATH": ""},
    )
    assert out.stdout.strip() == _digest(run[4])


# -- the scene -------------------------------------------------------------------------------


def _rect_distance(p: tuple[float, float], rect: tuple[float, float, float, float]) -> float:
    x0, y0, x1, y1 = rect
    dx = max(x0 - p[0], 0.0, p[0] - x1)
    dy = max(y0 - p[1], 0.0, p[1] - y1)
    return math.hypot(dx, dy)


def test_scenarios_keep_players_apart_and_clear_of_goal_goalie_and_ball():
    r, gap = W.player_radius, W.player_clearance
    guard = guard_position(W)
    goal = goal_rect(W)
    for i in range(400):
        seed = seeding.trial_seed(5, 0, i)
        s = draw_scenario(W, seed, seeding.rng(seed, 0))
        assert len(s.players) == W.players
        for j, p in enumerate(s.players):
            assert r + gap <= p[0] <= W.field_width - r - gap
            assert r < p[1] <= W.field_length - r - gap
            assert _rect_distance(p, goal) >= r + W.player_goal_margin - 1e-12
            assert math.dist(p, guard) >= r + W.robot_radius + gap
            assert math.dist(p, s.ball_position) >= r + W.ball_radius + gap
            for q in s.players[j + 1:]:
                assert math.dist(p, q) >= 2 * r + gap
        # The ball starts 4 m in front of the goal area, clear of the side walls, kicked at
        # 6..8 m/s towards the (widened) goal mouth.
        (x0, y0), (vx, vy) = s.ball_position, s.ball_velocity
        assert y0 - goal[3] == pytest.approx(W.start_distance, abs=1e-12)
        assert W.start_margin <= x0 <= W.field_width - W.start_margin
        assert W.speed_min <= s.ball_speed <= W.speed_max
        assert vy < 0
        aim_x = x0 + vx * (goal[3] - y0) / vy
        assert goal[0] - W.aim_widen - 1e-9 <= aim_x <= goal[2] + W.aim_widen + 1e-9


def test_scenario_is_a_function_of_the_seed():
    a = draw_scenario(W, 9, seeding.rng(9, 0))
    b = draw_scenario(W, 9, seeding.rng(9, 0))
    c = draw_scenario(W, 10, seeding.rng(10, 0))
    assert a == b and a != c


def test_an_overfull_field_is_refused():
    crowded = dataclasses.replace(W, players=400)
    with pytest.raises(ValueError, match="too full"):
        place_players(crowded, seeding.rng(0), (2.0, 4.3))


# -- rolling and the end of a trial ----------------------------------------------------------


def test_a_rolling_ball_decelerates_uniformly_and_stops():
    v0 = 1.2
    world = World(W, Scenario(0, (), (0.5, 2.5), (v0, 0.0)), with_robot=False)
    rows: list[tuple[float, ...]] = []
    while not world.done:
        world.advance_recording(1, rows)
    arr = np.array(rows)
    assert world.outcome == "stopped"
    # Constant deceleration a: v(t) = v0 - a t, so it stops at (v0 - stop_speed) / a ...
    a = W.rolling_deceleration
    assert world.t == pytest.approx((v0 - W.stop_speed) / a, abs=2 * W.dt)
    dv = -np.diff(arr[:, BVX]) / W.dt
    assert np.allclose(dv, a, rtol=1e-6)
    # ... having rolled v0^2 / 2a (less the last stop_speed^2 / 2a) in a straight line.
    assert arr[-1, BX] - 0.5 == pytest.approx((v0**2 - W.stop_speed**2) / (2 * a), abs=1e-3)
    assert np.all(arr[:, BY] == 2.5)
    assert world.advance(10) == 0  # a finished world does not step on


def test_every_trial_ends_with_one_of_the_outcomes(processes, arms):
    seen = set()
    for selector in selectors(arms):
        for i in range(10):
            result = run_trial(CFG, seeding.trial_seed(21, 0, i), selector, processes)
            assert result.outcome in OUTCOMES
            assert result.outcome != "timeout"  # rolling resistance stops every ball well in time
            assert result.duration_s == pytest.approx(result.steps * W.dt)
            assert result.duration_s <= W.time_limit
            last = result.events[-1] if result.events else None
            touch = first_touch(result)
            assert result.touched == (touch is not None)
            goals = [e.step for e in result.events if e.kind == "goal"]
            if result.outcome == "intercepted":
                # Touched, and no goal within the window after the touch (the trial lasts up
                # to that long after it).
                assert touch is not None and not goals
                assert result.steps <= touch + 1 + CONFIRM_STEPS
            elif result.outcome == "goal":
                assert last is not None and last.kind == "goal" and len(goals) == 1
                if touch is not None:  # a touch deflected in: conceded within the window
                    assert touch < goals[0] < touch + 1 + CONFIRM_STEPS
            else:
                assert touch is None
            # The scene facts are filled in; a touched ball was reachable, and an untouched
            # trial's ball path is the robot-free one, so it was goal-bound iff it went in.
            assert result.goal_bound is not None and result.reachable is not None
            if touch is not None:
                assert result.reachable
            else:
                assert result.goal_bound == (result.outcome == "goal")
            # Every cycle up to the first touch (or the end) was scored, none after it.
            scored = result.steps if touch is None else touch + 1
            assert result.cycles and result.cycles[0].t == 0.0
            assert len(result.cycles) == math.ceil(scored / round(CFG.processes.cycle_period / W.dt))
            seen.add(result.outcome)
    assert {"intercepted", "goal", "stopped"} <= seen


def test_stopped_outcome_means_the_ball_stopped():
    selector = FixedSelector("binary", 10.0)
    processes = build_processes(CFG)
    found = 0
    for i in range(40):
        seed = seeding.trial_seed(22, 0, i)
        result = run_trial(CFG, seed, selector, processes, record_trajectory=True)
        if result.outcome == "stopped":
            last = result.trajectory[-1]
            assert math.hypot(last[BVX], last[BVY]) < W.stop_speed
            found += 1
    assert found > 0


def test_time_limit_gives_timeout():
    cfg = CFG.replace("world", time_limit=0.5)
    world = World(cfg.world, Scenario(0, (), (0.5, 2.5), (3.0, 0.0)), with_robot=False)
    while not world.done:
        world.advance(37)
    assert world.outcome == "timeout" and world.steps == 500


# -- the forecast is the truth ---------------------------------------------------------------


def test_robot_free_forecast_equals_the_trials_ball_path(processes, arms):
    tick = round(W.control_period / W.dt)
    compared = diverged = 0
    for selector in selectors(arms)[:3]:
        for i in range(10):
            result = run_trial(CFG, seeding.trial_seed(31, 0, i), selector, processes, record_trajectory=True)
            assert result.scenario is not None
            truth = forecast(W, result.scenario)
            rows = result.trajectory
            touch = first_touch(result)
            # The goalie first changes the ball's path on the step it touches it.
            until = len(rows) if touch is None else touch
            assert truth.positions[0] == result.scenario.ball_position
            for k in range(1, len(truth.positions)):
                if k * tick > until:
                    break
                row = rows[k * tick - 1]
                assert row[T] == pytest.approx(k * truth.tick)
                assert math.dist(truth.positions[k], (row[BX], row[BY])) < 1e-9
                compared += 1
            # The scene facts are the robot-free path's.
            assert result.goal_bound == (truth.outcome == "goal")
            if touch is None:
                # Untouched by the goalie, the trial ends as and when the forecast does.
                assert (truth.outcome, truth.steps) == (result.outcome, result.steps)
                assert result.reachable == truth_reachable(truth)
            else:
                assert truth.steps > touch
                assert result.reachable and truth_reachable(truth)
                if any(math.dist(truth.positions[k], (rows[k * tick - 1][BX], rows[k * tick - 1][BY])) > 1e-6
                       for k in range(1, min(len(truth.positions), len(rows) // tick + 1))):
                    diverged += 1
    assert compared > 1000
    assert diverged > 0  # and after a touch the two do part


def guard(gain: float):
    """A goalie that keeps to the ball's x at up to 2 m/s: touches come often, at many angles."""
    def control(t, robot, ball, velocity):
        return (max(-2.0, min(2.0, gain * (ball[0] - robot[0]))), 0.0)
    return control


@pytest.mark.parametrize("seed", range(8))
def test_a_touched_trials_forecast_continued_from_its_snapshot_is_the_whole_robot_free_run(seed):
    """The forecast of a touched trial continued from the world's snapshot at the last control
    tick before the touch (World.snapshot / robot_free) is the robot-free run of the scene from
    its start, every field (positions, contacts, outcome, end, steps, collisions) bit for bit,
    over many scenes and touches: the goalie's presence before the touch changes nothing."""
    tick = round(W.control_period / W.dt)
    continued = 0
    for i in range(10):
        trial_seed = seeding.trial_seed(seed, 5, i)
        scenario = draw_scenario(W, trial_seed, seeding.rng(trial_seed, 0))
        world = World(W, scenario)
        world.watch = touch_watch(W, scenario)
        track: list = []
        world.advance_controlled(world.limit_steps, tick, guard(5.0 + i), track)
        if world.outcome != "intercepted":
            continue
        snap = world.before_touch
        assert snap is not None
        touch = next(e.step for e in world.events if e.kind == "robot")
        assert snap.steps % tick == 0 and touch - tick < snap.steps <= touch  # the touch's own tick
        got = forecast_continued(W, scenario, snap, track)
        assert got == forecast(W, scenario)
        assert after_touch(W, scenario, world, track) == got
        continued += 1
    assert continued >= 1


@pytest.mark.parametrize("seed", [12, 16])
def test_a_robot_free_world_goes_on_from_a_snapshot_at_any_contact_free_tick_bit_for_bit(seed):
    """From a snapshot at every control tick of a scene's robot-free run (none while the engine
    holds a contact), the forecast continued is the whole run's. The two scenes are ones where
    a continuation without the rolling joint's accumulated impulse parts from the run by a last
    bit after a later collision (14 of 10,000 ticks of seeds 0-19): so the test fails if the
    snapshot leaves out what warm-starts the engine's next step."""
    scenario = draw_scenario(W, seed, seeding.rng(seed, 0))
    whole = forecast(W, scenario)
    world = World(W, scenario, with_robot=False)
    track, taken, skipped = [scenario.ball_position], 0, 0
    while not world.done:
        world.advance(round(W.control_period / W.dt))
        track.append(world.ball_state()[0])
        snap = world.snapshot()
        if world.done:
            break
        if snap is None:  # the ball in (or just out of) a contact
            assert world.space._get_arbiters()
            skipped += 1
            continue
        assert forecast_continued(W, scenario, snap, track) == whole
        taken += 1
    assert taken > 300 and skipped > 0


def test_a_touched_trial_is_the_same_with_its_forecast_continued_or_re_run(processes, arms, monkeypatch):
    """run_trial's touched trials (goal_bound, the ceiling, extra_steps, the plan measure's last
    windows) come out the same with the forecast continued from the snapshot as re-run from the
    scene's start (the way before: no snapshot taken, ``touch_watch`` 0)."""
    from delibctl import trial

    def timeless(r: TrialResult):
        return (dataclasses.replace(r, samples=(), cycles=()),
                [dataclasses.replace(x, wall_ms=0.0) for x in r.samples],
                [dataclasses.replace(x, wall_ms=0.0) for x in r.cycles])

    seeds = [seeding.trial_seed(41, 0, i) for i in range(8)]
    chosen = [s for s in selectors(arms) if not s.needs_truth][:3]
    now = [timeless(run_trial(CFG, seed, sel, processes)) for sel in chosen for seed in seeds]
    monkeypatch.setattr(trial, "touch_watch", lambda w, scenario: 0.0)
    before = [timeless(run_trial(CFG, seed, sel, processes)) for sel in chosen for seed in seeds]
    assert sum(r[0].touched for r in now) >= 5
    assert now == before


def test_without_a_snapshot_before_the_touch_the_forecast_is_run_whole():
    """A touch with no snapshot (none taken, or not at a tick): the forecast from the start."""
    scenario = draw_scenario(W, 12, seeding.rng(12, 0))
    world = World(W, scenario)
    assert world.before_touch is None and world.watch == 0.0  # a World watches only if told to
    track = [scenario.ball_position]
    assert after_touch(W, scenario, world, track) == forecast(W, scenario)
    snap = world.snapshot()
    assert snap is not None
    world.advance(3)
    off_tick = world.snapshot()
    assert off_tick is not None and forecast_continued(W, scenario, off_tick, track) is None


def test_forecast_lookups():
    truth = forecast(W, Scenario(0, (), (2.0, 4.3), (0.0, -1.0)))
    assert truth.outcome == "stopped" and truth.goal_time is None
    assert truth.at(-1.0) == truth.positions[0]
    assert truth.at(1e6) == truth.positions[-1]
    assert truth.at(0.5) == truth.positions[50]
    first = next(truth.samples(0.5))
    assert first[0] == pytest.approx(0.01) and first[1:] == truth.positions[51]
    goal = forecast(W, Scenario(0, (), (2.0, 4.3), (0.0, -7.0)))
    assert goal.outcome == "goal" and goal.goal_time == goal.end_time > 0


def test_perfect_goalie_records_its_real_compute_time(processes):
    """Regression: the perfect arm's Deliberation got its wall time in the ``conclusive`` slot."""
    result = run_trial(CFG, seeding.trial_seed(8, 0, 0), PerfectSelector(), processes)
    assert result.samples and all(s.wall_ms > 0 and s.modelled_ms == 0.0 for s in result.samples)
    assert {c.source for c in result.cycles} == {"perfect"}


def test_the_engines_step_without_pymunks_wrapper_is_pymunks_step_bit_for_bit():
    """World steps with the engine's own call (engine.engine_step): every step's ball and
    goalie state and every collision event equal pymunk's Space.step's, scene for scene."""
    from delibctl import seeding
    from delibctl.config import DEFAULT
    from delibctl.world.field import draw_scenario
    from delibctl.world.engine import engine_step
    from delibctl.world.simulator import World

    w = DEFAULT.world
    for seed in range(12):
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
        fast, slow = World(w, scenario), World(w, scenario)
        assert fast._step is not fast.space.step  # the direct call is in use with this pymunk
        slow._step = slow.space.step
        for _ in range(2500):
            fast._step(w.dt)
            slow._step(w.dt)
            assert (fast.ball.position, fast.ball.velocity, fast.robot.position, fast.robot.velocity) == (
                slow.ball.position, slow.ball.velocity, slow.robot.position, slow.robot.velocity)
        assert fast._events == slow._events
    # Many steps in one call (World.advance, advance_controlled): the same as pymunk's step one by one.
    for seed in range(12, 24):
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
        fast, slow = World(w, scenario), World(w, scenario)
        slow._step = slow.space.step
        slow._steps = lambda n, dt, ended, world=slow: _one_by_one(world, n, dt, ended)  # type: ignore[misc]
        # ... and counting the steps itself (the fast world reads the engine's step stamp).
        slow._event_step = lambda world=slow: world.steps + world._substep  # type: ignore[misc]
        while not fast.done:
            assert fast.advance(97) == slow.advance(97)
            assert (fast.ball.position, fast.ball.velocity, fast.steps, fast.outcome) == (
                slow.ball.position, slow.ball.velocity, slow.steps, slow.outcome)
        assert slow.done and fast._events == slow._events
    # Something queued during a step (here: a post-step callback) is done as pymunk's step does it.
    world = World(w, draw_scenario(w, 0, seeding.rng(0, 0)))
    step = engine_step(world.space)
    step(w.dt)
    ran = []
    world.space.add_post_step_callback(lambda space, key: ran.append(key), "k")
    step(w.dt)
    assert ran == ["k"] and not world.space._post_step_callbacks


def test_what_a_collision_callback_queues_is_done_after_its_step_as_pymunks_step_does():
    """A callback that queues a post-step callback (none of the world's do, but one may): the
    many-step loop pauses after that step for pymunk's after-step work, as Space.step would
    (each post-step callback notes the step it ran after)."""
    from delibctl import seeding
    from delibctl.config import DEFAULT
    from delibctl.world.field import draw_scenario
    from delibctl.world.simulator import World

    w = DEFAULT.world

    class Noting(World):
        def _on_begin(self, arbiter, space, data):  # type: ignore[no-untyped-def]
            super()._on_begin(arbiter, space, data)
            space.add_post_step_callback(lambda s, key: self.after.append((key, self._event_step())),
                                         len(self._events))

    seen = 0
    for seed in range(6):
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
        fast, slow = Noting(w, scenario), Noting(w, scenario)
        fast.after, slow.after = [], []  # type: ignore[attr-defined]
        steps_at: list[list[int]] = [[], []]
        for world, at in ((fast, steps_at[0]), (slow, steps_at[1])):
            if world is slow:
                world._steps = lambda n, dt, ended, world=world: _one_by_one(world, n, dt, ended)  # type: ignore[misc]
            while not world.done:
                world.advance(50)
                at.append(len(world.after))  # type: ignore[attr-defined]
        assert fast._events == slow._events and fast.after == slow.after  # type: ignore[attr-defined]
        assert steps_at[0] == steps_at[1]  # each done by the end of the same advance
        assert not fast._queued and not fast.space._post_step_callbacks
        seen += len(fast.after)  # type: ignore[attr-defined]
    assert seen > 0  # the scenes had collisions


def _one_by_one(world, n, dt, ended):  # type: ignore[no-untyped-def]
    """pymunk's own step, one call per step, the step's index where the callbacks read it."""
    for i in range(n):
        world._substep = i
        world.space.step(dt)
        if ended:
            return i + 1
    return n


FALLBACK_PROBE = r"""
import pickle, sys
from dataclasses import replace
import pymunk  # loads the engine; from here on our modules cannot reach it
if sys.argv[1] == "without":
    sys.modules["pymunk._chipmunk"] = None  # an import of it now raises ImportError
from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.trial import run_trial
from delibctl.world import engine
assert (engine.lib is None) == (sys.argv[1] == "without")
processes = build_processes(DEFAULT)
results = [run_trial(DEFAULT, seeding.trial_seed(3, 0, k), FixedSelector("quantitative", 100.0), processes)
           for k in range(4)]
def timeless(records):  # wall-clock compute times differ from run to run; the rest may not
    return [replace(x, wall_ms=0.0) for x in records]
sys.stdout.buffer.write(pickle.dumps([(r.outcome, r.steps, r.extra_steps, timeless(r.samples), timeless(r.cycles))
                                      for r in results]))
"""


def test_without_the_engines_own_functions_the_world_runs_pymunks_api_to_the_same_results():
    """Another pymunk (no pymunk._chipmunk to reach): every step is Space.step, every read a
    property, the steps counted by the loop; the trials come out exactly as with the engine's."""
    import pickle
    import subprocess
    import sys

    out = {}
    for mode in ("with", "without"):
        done = subprocess.run([sys.executable, "-c", FALLBACK_PROBE, mode], capture_output=True, check=False)
        assert done.returncode == 0, done.stderr.decode()[-2000:]
        out[mode] = pickle.loads(done.stdout)
    assert out["with"] == out["without"]
    assert any(outcome == "intercepted" for outcome, *_ in out["with"])
