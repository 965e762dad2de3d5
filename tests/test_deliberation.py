"""The deliberative layer (section IV.A, Figures 6-8): three ball predictors and their costs."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from delibctl import seeding
from delibctl.config import DEFAULT, KnowledgeConfig
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import PROCESS_NAMES, build_processes
from delibctl.deliberation.base import Deliberation, plan_interception, reach_time
from delibctl.deliberation.knowledge import Knowledge, acquire
from delibctl.deliberation.path import time_to, travel
from delibctl.perception import ProblemClass
from delibctl.trial import run_trial
from delibctl.world.layout import Scenario, goal_rect
from delibctl.world.scene import Scene
from delibctl.world.simulator import Observation, World

CFG = DEFAULT
W = CFG.world
P = CFG.processes


@pytest.fixture(scope="module")
def knowledge() -> Knowledge:
    return acquire(W, P, CFG.knowledge)


@pytest.fixture(scope="module")
def processes(knowledge):
    return build_processes(CFG, knowledge)


def scene_and_obs(scenario: Scenario, steps: int = 0) -> tuple[World, Scene, Observation]:
    world = World(W, scenario)
    world.advance(steps)
    return world, Scene(world.space, W.ball_radius), world.observe()


def true_position(scenario: Scenario, t: float) -> tuple[float, float]:
    """Where the ball really is ``t`` s into a robot-free run of ``scenario``."""
    world = World(W, scenario, with_robot=False)
    world.advance(round(t / W.dt))
    return world.ball_state()[0]


def strip(d: Deliberation) -> Deliberation:
    return dataclasses.replace(d, wall_ms=0.0)


# -- Figure 8: the time model ----------------------------------------------------------------


def test_modelled_times_are_figure_8(processes):
    assert tuple(processes) == PROCESS_NAMES
    assert processes["binary"].budgets_ms == (10.0,)
    assert processes["qualitative"].budgets_ms == (20.0, 30.0, 40.0)
    assert processes["quantitative"].budgets_ms == (40.0, 70.0, 100.0)
    # 10 ms overhead + 0.1 ms per element examined, once per collision reasoned through.
    assert processes["qualitative"].links_for(30.0) == 2
    assert processes["quantitative"].links_for(100.0) == 3
    assert processes["binary"].links_for(10.0) == 0
    with pytest.raises(ValueError, match="no 50 ms budget"):
        processes["quantitative"].links_for(50.0)


def test_knowledge_bases_have_100_and_300_elements(knowledge, processes):
    assert processes["binary"].elements == 0
    assert processes["qualitative"].elements == 100
    assert processes["quantitative"].elements == 300
    assert len(knowledge.qualitative_cases) == 100
    assert len(knowledge.quantitative_cases) == 300
    # The qualitative base abstracts the first 100 of the same observations.
    assert knowledge.qualitative_cases == knowledge.quantitative_cases[:100]


def test_deliberations_are_charged_their_budget(processes):
    _, scene, obs = scene_and_obs(Scenario(0, ((2.0, 2.0),), (2.0, 4.3), (0.3, -7.0)))
    for proc in processes.values():
        out = proc.deliberate_all(scene, obs)
        assert set(out) == set(proc.budgets_ms)
        for b, d in out.items():
            assert d.modelled_ms == b and d.budget_ms == b and d.process == proc.name


def test_used_time_model_charges_only_the_links_reasoned_through(knowledge):
    cfg = CFG.replace("processes", time_model="used")
    procs = build_processes(cfg, knowledge)
    # Straight at the goal: no collision to reason through, so one link's time is charged.
    _, scene, obs = scene_and_obs(Scenario(0, (), (2.0, 4.3), (0.0, -7.0)))
    quant = procs["quantitative"].deliberate(scene, obs, 100.0)
    assert quant.collisions == 0 and quant.modelled_ms == 40.0
    assert procs["binary"].deliberate(scene, obs, 10.0).modelled_ms == 10.0
    # Off the far wall and back: one collision reasoned through -> 40 ms; the cap still holds.
    _, scene, obs = scene_and_obs(Scenario(0, (), (2.0, 4.3), (0.0, 7.0)))
    for budget, expected in ((40.0, 40.0), (70.0, 40.0), (100.0, 40.0)):
        d = procs["quantitative"].deliberate(scene, obs, budget)
        assert d.collisions == 1 and d.modelled_ms == expected
    # Into a corner region: several collisions, each charged, never beyond the budget.
    _, scene, obs = scene_and_obs(Scenario(0, (), (3.5, 4.5), (4.0, 3.0)))
    for budget in (40.0, 70.0, 100.0):
        d = procs["quantitative"].deliberate(scene, obs, budget)
        assert d.modelled_ms == pytest.approx(10.0 + 30.0 * max(1, d.collisions))
        assert d.modelled_ms <= budget


# -- knowledge acquisition -------------------------------------------------------------------


def test_knowledge_acquisition_is_deterministic(knowledge):
    again = acquire.__wrapped__(W, P, CFG.knowledge)  # bypass the cache: really observe again
    assert again == knowledge
    other = acquire.__wrapped__(W, P, KnowledgeConfig(seed=CFG.knowledge.seed + 1))
    assert other.cases != knowledge.cases


def test_knowledge_is_what_the_world_does(knowledge):
    """Every case is a real collision: incoming into the surface, leaving at 0.9 of it."""
    kinds = {c.kind for c in knowledge.cases}
    assert kinds == {"wall", "player"}
    for c in knowledge.cases:
        n = c.normal
        assert math.hypot(*n) == pytest.approx(1.0)
        vin = -(c.velocity[0] * n[0] + c.velocity[1] * n[1])
        vout = c.result[0] * n[0] + c.result[1] * n[1]
        assert vin > 0
        assert vout / vin == pytest.approx(W.restitution, rel=0.01)


def test_knowledge_round_trips_through_json_with_identical_predictions(knowledge, processes):
    text = knowledge.to_json()
    json.loads(text)  # plain JSON
    loaded = Knowledge.from_json(text)
    assert loaded == knowledge
    assert loaded.to_json() == text
    reloaded = build_processes(CFG, loaded)
    rng = seeding.rng(3, 7)
    for _ in range(25):
        heading = float(rng.uniform(-math.pi, math.pi))
        speed = float(rng.uniform(1.0, 8.0))
        start = (float(rng.uniform(0.3, 3.7)), float(rng.uniform(0.6, 4.7)))
        sc = Scenario(0, ((1.0, 2.5), (3.0, 3.5)), start, (speed * math.cos(heading), speed * math.sin(heading)))
        _, scene, obs = scene_and_obs(sc)
        for name in PROCESS_NAMES:
            a = processes[name].deliberate_all(scene, obs)
            b = reloaded[name].deliberate_all(scene, obs)
            for budget in a:
                da, db = strip(a[budget]), strip(b[budget])
                assert (da.predicted, da.path, da.plan, da.collisions) == (db.predicted, db.path, db.plan, db.collisions)


@pytest.mark.parametrize(
    "text, message",
    [
        ("not json", "malformed"),
        ('{"format": "other"}', "not a delibctl-knowledge/1"),
        ('{"format": "delibctl-knowledge/1", "seed": 1}', "malformed"),
        (
            (
                '{"format": "delibctl-knowledge/1", "seed": 1, "qualitative_elements": 2,'
                ' "quantitative_elements": 3, "cases": [["wall", 1, 0, -1, 0, -0.9, 0]]}'
            ),
            "fewer cases",
        ),
    ],
)
def test_malformed_knowledge_is_refused(text, message):
    with pytest.raises(ValueError, match=message):
        Knowledge.from_json(text)


# -- predicted paths -------------------------------------------------------------------------


def test_rolling_kinematics():
    assert travel(2.0, 0.5, 1.0) == pytest.approx(1.75)
    assert travel(2.0, 0.5, 10.0) == pytest.approx(4.0)  # stopped after 4 s, 4 m
    assert travel(2.0, 0.5, -1.0) == 0.0
    assert time_to(2.0, 0.5, 1.75) == pytest.approx(1.0)
    assert time_to(2.0, 0.5, 4.5) == math.inf


def test_binary_never_reasons_through_a_collision(processes):
    # Towards the far wall: binary's prediction stops at the contact and it cannot tell.
    world, scene, obs = scene_and_obs(Scenario(0, (), (2.0, 4.3), (0.0, 7.0)))
    d = processes["binary"].deliberate(scene, obs, 10.0)
    contact_y = W.field_length - W.ball_radius
    assert d.collisions == 0 and d.plan is None and not d.conclusive
    assert d.predicted == pytest.approx((2.0, contact_y), abs=1e-4)
    assert d.trajectory.position(5.0) == pytest.approx((2.0, contact_y), abs=1e-4)
    # The other two reason through it and predict the rebound where the world puts it.
    actual = true_position(world.scenario, P.cycle_period)
    assert math.dist(d.predicted, actual) > 0.5
    for name in ("qualitative", "quantitative"):
        e = processes[name].deliberate(scene, obs, processes[name].budgets_ms[0])
        assert e.collisions == 1
        assert math.dist(e.predicted, actual) < 0.02, name


def test_path_to_goal_is_found_and_timed(processes):
    scenario = Scenario(0, (), (2.3, 4.3), (-0.4, -7.0))
    _, scene, obs = scene_and_obs(scenario)
    robot_free = World(W, scenario, with_robot=False)
    while not robot_free.done:
        robot_free.advance(1)
    assert robot_free.outcome == "goal"
    for proc in processes.values():
        d = proc.deliberate(scene, obs, proc.budgets_ms[-1])
        assert d.trajectory.goal_time == pytest.approx(robot_free.t, abs=2 * W.dt)  # type: ignore[attr-defined]
        assert d.plan is not None and d.conclusive
        # The goalie meets the ball inside the defence band, in time (after thinking).
        _, ty = d.plan.target
        assert W.goal_depth + W.robot_radius <= ty <= W.goal_depth + W.defence_band
        reach = reach_time(math.dist(d.plan.target, obs.robot_position), W.robot_max_speed, W.robot_max_acceleration)
        assert d.modelled_ms / 1000 + reach <= d.plan.ball_time - obs.t + 1e-9


def test_no_plan_without_a_goal():
    obs = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (0.0, 0.0))
    assert plan_interception([(0.1, 2.0, 1.0)], None, obs, W, 0.0) is None
    # A path that never enters the band where the goalie may stand gives no plan either.
    assert plan_interception([(0.1, 0.01, 1.0)], 0.5, obs, W, 0.0) is None
    # Too late to get there first: the last point of the band, as a best effort.
    late = plan_interception([(0.01, 0.5, 1.0), (0.02, 0.5, 0.9)], 0.03, obs, W, 0.0)
    assert late is not None and late.target == (0.5, 0.9) and late.ball_time == pytest.approx(0.02)


def test_reach_time_is_the_trapezoidal_profile():
    vmax, amax = W.robot_max_speed, W.robot_max_acceleration
    assert reach_time(0.0, vmax, amax) == 0.0
    assert reach_time(0.25, vmax, amax) == pytest.approx(0.5)  # accelerate, then brake
    assert reach_time(1.0, vmax, amax) == pytest.approx(1.0)  # just touches 2 m/s
    assert reach_time(3.0, vmax, amax) == pytest.approx(2.0)  # 1 m ramps + 2 m cruising


def test_deeper_chains_contain_shallower_ones(processes):
    _, scene, obs = scene_and_obs(Scenario(0, (), (3.5, 4.5), (4.0, 3.0)))
    for name in ("qualitative", "quantitative"):
        proc = processes[name]
        out = proc.deliberate_all(scene, obs)
        paths = [out[b].path for b in proc.budgets_ms]
        assert [len(p) for p in paths] == [3, 4, 5]  # a corner: three collisions ahead
        for shallow, deep in itertools.pairwise(paths):
            assert deep[: len(shallow)] == shallow
        for b in proc.budgets_ms:
            assert strip(proc.deliberate(scene, obs, b)) == strip(out[b])


# -- accuracy: the paper's premise -----------------------------------------------------------


def collect(processes, name: str, trials: int, seed: int):
    budget = max(processes[name].budgets_ms)
    free, collision = [], []
    for i in range(trials):
        result = run_trial(CFG, seeding.trial_seed(seed, 0, i), FixedSelector(name, budget), processes)
        for c in result.cycles:
            pc = ProblemClass.from_index(c.problem_class)
            (collision if pc.wall or pc.object else free).append(c.error)
    return np.array(free), np.array(collision)


@pytest.fixture(scope="module")
def errors(processes):
    return {name: collect(processes, name, 40, seed=41) for name in PROCESS_NAMES}


def test_error_is_near_zero_without_a_collision_ahead(errors):
    """Between collisions every process knows the ball's motion: it rolls straight and slows."""
    for name, (free, _) in errors.items():
        assert len(free) > 300
        assert free.mean() < 1e-3, name
        assert free.max() < 0.01, name  # a cycle cut short at the goal mouth or the goalie


def test_more_knowledge_predicts_collisions_better(errors):
    """Over cycles with an impending wall or object collision: quantitative < qualitative < binary."""
    coll = {name: e[1] for name, e in errors.items()}
    assert all(len(v) > 200 for v in coll.values())
    q, ql, b = coll["quantitative"].mean(), coll["qualitative"].mean(), coll["binary"].mean()
    assert q < ql < b, (q, ql, b)
    assert q < 0.5 * ql and ql < 0.5 * b


def test_larger_budgets_are_no_worse_on_the_same_cycles(processes):
    for name in ("qualitative", "quantitative"):
        budgets = processes[name].budgets_ms
        by_budget: dict[float, list[float]] = {b: [] for b in budgets}
        for i in range(25):
            seed = seeding.trial_seed(42, 0, i)
            result = run_trial(CFG, seed, FixedSelector(name, budgets[-1]), processes, score_all_budgets=True)
            for s in result.samples:
                pc = ProblemClass.from_index(s.problem_class)
                if pc.wall or pc.object:
                    by_budget[s.budget_ms].append(s.error)
        means = [float(np.mean(by_budget[b])) for b in budgets]
        assert len({len(v) for v in by_budget.values()}) == 1  # the very same cycles
        # A deeper chain is never worse by more than a millimetre on average (a third
        # collision within one cycle is rare, and mispredicting it costs little) ...
        assert all(deep <= shallow + 1e-3 for shallow, deep in itertools.pairwise(means)), (name, means)
        # ... and the largest budget beats the smallest.
        assert means[-1] < means[0], (name, means)


def test_goal_rect_matches_field():
    x0, y0, x1, y1 = goal_rect(W)
    assert (x1 - x0, y1 - y0) == pytest.approx((W.goal_width, W.goal_depth))
    assert (x0 + x1) / 2 == pytest.approx(W.field_width / 2) and y0 == 0.0
