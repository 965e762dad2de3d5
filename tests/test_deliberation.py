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
from delibctl.perception import PAPER_FEATURES
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import PROCESS_NAMES, build_processes
from delibctl.deliberation.base import (
    Deliberation,
    meeting_box,
    plan_interception,
    reach_time,
    reach_time_from_rest,
)
from delibctl.deliberation.knowledge import Knowledge, acquire, mean_relative_error
from delibctl.deliberation.quantitative import QuantitativeProcess
from delibctl.perception import PAPER_LAYOUT
from delibctl.trial import run_trial
from delibctl.world.field import Scenario, contact_radius, goal_centre, goal_rect, goalie_box
from delibctl.world.rolling import time_to, travel
from delibctl.world.scene import Scene
from delibctl.world.simulator import Observation, World

# The deliberative layer as the paper has it: Figure 8's arm set (chains of 1, 2 or 3
# collisions), its 72 classes, and predictions scored by their error over the horizon. The default
# config differs in all three (issue 26's tuning: a fourth link, the arrival feature, the plan
# measure): test_the_default_offers_a_fourth_link_at_figure_8s_rate.
CFG = (DEFAULT.replace("processes", max_chain=3).replace("perception", features=list(PAPER_FEATURES))
       .replace("evaluation", measure="horizon"))
W = CFG.world
P = CFG.processes
CONTACT = contact_radius(W)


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


def test_the_default_offers_a_fourth_link_at_figure_8s_rate(knowledge):
    default = build_processes(DEFAULT, knowledge)
    assert DEFAULT.processes.max_chain == 4
    assert default["qualitative"].budgets_ms == (20.0, 30.0, 40.0, 50.0)
    assert default["quantitative"].budgets_ms == (40.0, 70.0, 100.0, 130.0)
    assert default["binary"].budgets_ms == (10.0,)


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


def test_the_free_time_model_charges_nothing_and_keeps_the_budgets_depth(knowledge):
    """The decomposition's reference: no delay and no reasoning time, the same chains."""
    charged = build_processes(CFG, knowledge)
    free = build_processes(CFG.replace("processes", time_model="free"), knowledge)
    assert free["quantitative"].budgets_ms == (40.0, 70.0, 100.0)  # the budgets still say the depth
    box = meeting_box(W)
    for scenario in (Scenario(0, (), (2.0, 4.3), (0.0, 7.0)), Scenario(0, (), (3.5, 4.5), (4.0, 3.0)),
                     Scenario(0, ((2.0, 2.0),), (2.0, 4.3), (0.3, -7.0))):
        _, scene, obs = scene_and_obs(scenario)
        for name in PROCESS_NAMES:
            a, b = charged[name].deliberate_all(scene, obs), free[name].deliberate_all(scene, obs)
            for budget, d in b.items():
                assert d.modelled_ms == 0.0 and d.budget_ms == budget
                assert (d.collisions, d.path, d.conclusive) == (a[budget].collisions, a[budget].path, a[budget].conclusive)
                # Its plan is made as if it took effect at once (no delay before the goalie moves).
                if d.conclusive:
                    assert d.plan == plan_interception(d.trajectory.samples_in(W.plan_spacing, box), obs, W, 0.0)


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


def test_the_exact_law_is_what_the_simulator_does_at_walls_and_players(knowledge):
    """case_adaptation = "exact" predicts a collision's outcome by the law of a static,
    frictionless obstacle; against every stored collision of each kind it is within 1% of the
    outgoing speed, bar at most one in a hundred (a corner, where two walls act in one step)."""
    cfg = CFG.replace("processes", case_adaptation="exact")
    exact = QuantitativeProcess(cfg.world, cfg.processes, knowledge)
    assert exact.elements == 300 and exact.budgets_ms == (40.0, 70.0, 100.0)  # its cost is Figure 8's as before
    for kind in ("wall", "player"):
        cases = [c for c in knowledge.cases if c.kind == kind]
        errors = sorted(math.dist(exact.respond(c.velocity, c.normal, kind), c.result) / math.hypot(*c.result)
                        for c in cases)
        assert len(cases) >= 50, kind
        assert errors[len(errors) // 2] < 1e-3, kind  # typically exact to the engine's step
        assert sum(e > 0.01 for e in errors) <= len(errors) / 100, (kind, errors[-3:])
    # The stored outcome it replaces is further off (the nearest element is another collision).
    stored = QuantitativeProcess(CFG.world, CFG.processes, knowledge)
    held_out = acquire.__wrapped__(W, dataclasses.replace(P, quantitative_elements=400), KnowledgeConfig(seed=999)).cases
    assert mean_relative_error(exact.respond, held_out) < 0.01 < mean_relative_error(stored.respond, held_out)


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
    # The other two reason through it and predict the rebound near where the world puts it.
    actual = true_position(world.scenario, P.cycle_period)
    assert math.dist(d.predicted, actual) > 0.5
    rebound = contact_y - actual[1]  # how far the ball has rolled back since the bounce
    assert rebound > 0.5
    # Head on, the sign calculus is exact up to its mean speed ratio: about a centimetre.
    e = processes["qualitative"].deliberate(scene, obs, processes["qualitative"].budgets_ms[0])
    assert e.collisions == 1
    assert math.dist(e.predicted, actual) < 0.02
    # The quantitative process replays its nearest element's outcome (approximate knowledge,
    # about 15% relative velocity error at 300 elements): off by a share of the rebound, still
    # far closer than binary.
    e = processes["quantitative"].deliberate(scene, obs, processes["quantitative"].budgets_ms[0])
    assert e.collisions == 1
    assert math.dist(e.predicted, actual) < 0.2 * rebound
    assert math.dist(e.predicted, actual) < 0.2 * math.dist(d.predicted, actual)


def test_path_to_goal_is_found_and_timed(processes):
    scenario = Scenario(0, (), (2.3, 4.3), (-0.4, -7.0))
    _, scene, obs = scene_and_obs(scenario)
    robot_free = World(W, scenario, with_robot=False)
    while not robot_free.done:
        robot_free.advance(1)
    assert robot_free.outcome == "goal"
    x_lo, x_hi, y_lo, y_hi = goalie_box(W)
    assert obs.robot_velocity == (0.0, 0.0)
    for proc in processes.values():
        d = proc.deliberate(scene, obs, proc.budgets_ms[-1])
        assert d.trajectory.goal_time == pytest.approx(robot_free.t, abs=2 * W.dt)  # type: ignore[attr-defined]
        assert d.plan is not None and d.conclusive and not d.plan.rush
        # The goalie stands inside its box, where the ball passes within touch ...
        tx, ty = d.plan.target
        assert x_lo <= tx <= x_hi and y_lo <= ty <= y_hi
        t = d.plan.ball_time - obs.t
        slack = CONTACT - math.dist(d.trajectory.position(t), d.plan.target)
        assert slack >= -1e-9
        # ... and the real ball (no collision on the way: every process predicts it) does too.
        assert math.dist(true_position(scenario, t), d.plan.target) <= CONTACT + 1e-3
        # It gets within touch in time (after thinking), from rest.
        need = max(0.0, math.dist(d.plan.target, obs.robot_position) - slack)
        reach = reach_time(need, 0.0, 0.0, W.robot_max_speed, W.robot_max_acceleration)
        assert d.modelled_ms / 1000 + reach <= t + 1e-9
        # It is the first such point of the path: at every earlier sample the ball is out of
        # touch or gets there first.
        for ts, x, y in d.trajectory.samples_in(W.plan_spacing, meeting_box(W)):
            if ts >= t - 1e-12:
                break
            gx, gy = min(max(x, x_lo), x_hi), min(max(y, y_lo), y_hi)
            s = CONTACT - math.hypot(x - gx, y - gy)
            if s >= 0:
                late = reach_time(max(0.0, math.dist((gx, gy), obs.robot_position) - s), 0.0, 0.0,
                                  W.robot_max_speed, W.robot_max_acceleration)
                assert d.modelled_ms / 1000 + late > ts


def plan_interception_at(samples, obs, w, delay):
    """The planner with the goalie meeting the ball's centre itself (``plan_offset`` 0): the
    geometry of touch and timing, apart from where on its body the goalie takes the ball."""
    return plan_interception(samples, obs, dataclasses.replace(w, plan_offset=0.0), delay)


def test_plans_wherever_the_path_comes_within_touch_of_the_goalie_box():
    """Not only goal-bound paths: any path passing within the contact radius of the box."""
    obs = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (0.0, 0.0))
    x_lo, x_hi, y_lo, y_hi = goalie_box(W)
    # A path through the box that never reaches the goal still gets a plan, at its first point.
    plan = plan_interception_at([(1.0, 2.0, 1.0), (1.1, 2.3, 1.0)], obs, W, 0.0)
    assert plan is not None and plan.target == (2.0, 1.0) and plan.ball_time == 1.0 and not plan.rush
    # A path outside the box but within touch of its edge: the goalie stands on the edge.
    plan = plan_interception_at([(1.0, x_lo - 0.09, 1.0)], obs, W, 0.0)
    assert plan is not None and plan.target == (x_lo, 1.0)
    plan = plan_interception_at([(1.0, 2.0, y_hi + CONTACT - 0.01)], obs, W, 0.0)
    assert plan is not None and plan.target == (2.0, y_hi)
    # Out of touch from anywhere in the box: no plan.
    assert plan_interception_at([(1.0, 2.0, y_hi + CONTACT + 0.01)], obs, W, 0.0) is None
    assert plan_interception_at([(1.0, x_hi + CONTACT + 0.01, 1.0)], obs, W, 0.0) is None
    assert plan_interception_at([], obs, W, 0.0) is None
    # The contact radius counts: a point the goalie's centre cannot reach in time but whose
    # touch it can.
    vmax, amax = W.robot_max_speed, W.robot_max_acceleration
    near = (0.5, 2.0 + 0.30, 0.45)  # along the guard line; 0.5 s from rest covers 0.25 m
    assert reach_time_from_rest(0.30, vmax, amax) > 0.5
    assert reach_time_from_rest(0.30 - CONTACT, vmax, amax) <= 0.5
    far = (0.5, 2.0 + 0.45, 0.45)
    assert reach_time_from_rest(0.45 - CONTACT, vmax, amax) > 0.5
    plan = plan_interception_at([near], obs, W, 0.0)
    assert plan is not None and not plan.rush and plan.target == (2.3, 0.45) and plan.ball_time == 0.5
    plan = plan_interception_at([far], obs, W, 0.0)
    assert plan is not None and plan.rush
    # The first point in time wins, not the nearest.
    plan = plan_interception_at([near, (0.6, 2.0, 0.45)], obs, W, 0.0)
    assert plan is not None and plan.target == (2.3, 0.45)
    # Too late everywhere: the point it misses by the least time, to be rushed at.
    late = plan_interception_at([(0.01, 0.5, 1.0), (0.02, 0.5, 0.9)], obs, W, 0.0)
    assert late is not None and late.rush
    assert late.target == (0.5, 0.9) and late.ball_time == pytest.approx(0.02)
    # (the least late, not the last: here the ball runs away from the goalie)
    late = plan_interception_at([(0.01, 2.3, 0.45), (0.02, 3.5, 0.45)], obs, W, 0.0)
    assert late is not None and late.rush and late.target == (2.3, 0.45)
    # The thinking delay counts against the goalie too.
    assert not plan_interception_at([near], obs, W, 0.0).rush
    assert plan_interception_at([near], obs, W, 0.2).rush


def test_plans_account_for_the_goalies_current_velocity():
    point = (1.0, 3.0, 0.45)  # 1 m along the guard line, 1 s away: 0.8785 m to cover
    need = 1.0 - CONTACT
    vmax, amax = W.robot_max_speed, W.robot_max_acceleration
    assert reach_time_from_rest(need, vmax, amax) < 1.0
    at_rest = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (0.0, 0.0))
    assert not plan_interception_at([point], at_rest, W, 0.0).rush
    # Running the other way at full speed it must stop first: too late.
    away = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (-2.0, 0.0))
    assert reach_time(need, -2.0, 0.0, vmax, amax) > 1.0
    assert plan_interception_at([point], away, W, 0.0).rush
    # Already running towards it: in time for a point it could not reach from rest.
    sooner = (0.7, 3.0, 0.45)
    assert reach_time_from_rest(need, vmax, amax) > 0.7
    towards = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (2.0, 0.0))
    assert not plan_interception_at([sooner], towards, W, 0.0).rush
    assert plan_interception_at([sooner], at_rest, W, 0.0).rush


def test_the_goalie_meets_the_ball_on_the_goal_side_of_its_centre():
    """plan_offset: the target is that share of the contact radius from the ball's predicted
    centre towards the goal's centre, so the ball strikes the goalie's front; the touch that
    leaves still counts for timing."""
    obs = Observation(0.0, (2.0, 3.0), (0.0, -1.0), (2.0, 0.45), (0.0, 0.0))
    gx, gy = goal_centre(W)
    point = (1.0, 2.6, 1.2)
    plan = plan_interception([point], obs, W, 0.0)
    ux, uy = gx - point[1], gy - point[2]
    norm = math.hypot(ux, uy)
    want = (point[1] + ux / norm * W.plan_offset * CONTACT, point[2] + uy / norm * W.plan_offset * CONTACT)
    assert W.plan_offset > 0 and plan is not None and plan.target == pytest.approx(want)
    assert math.dist(plan.target, point[1:]) == pytest.approx(W.plan_offset * CONTACT)
    assert plan_interception_at([point], obs, W, 0.0).target == point[1:]



def test_an_inconclusive_chain_makes_no_plan(processes):
    # Across the goalie's box towards a side wall: binary's path crosses the box but stops,
    # unresolved, at the wall, so it plans nothing; the others reason through and plan.
    _, scene, obs = scene_and_obs(Scenario(0, (), (2.0, 1.0), (-2.5, 0.0)))
    d = processes["binary"].deliberate(scene, obs, 10.0)
    assert not d.conclusive and d.plan is None
    assert next(iter(d.trajectory.samples_in(W.plan_spacing, meeting_box(W))), None) is not None
    for name in ("qualitative", "quantitative"):
        e = processes[name].deliberate(scene, obs, processes[name].budgets_ms[-1])
        assert e.conclusive and e.plan is not None, name


def test_reach_time_is_the_bang_bang_profile_from_the_current_velocity():
    vmax, amax = W.robot_max_speed, W.robot_max_acceleration
    # From rest: the trapezoid.
    assert reach_time_from_rest(0.0, vmax, amax) == 0.0
    assert reach_time_from_rest(0.25, vmax, amax) == pytest.approx(0.5)  # accelerate, then brake
    assert reach_time_from_rest(1.0, vmax, amax) == pytest.approx(1.0)  # just touches 2 m/s
    assert reach_time_from_rest(3.0, vmax, amax) == pytest.approx(2.0)  # 1 m ramps + 2 m cruising
    for d in (0.0, 0.1, 0.25, 1.0, 3.0):
        assert reach_time(d, 0.0, 0.0, vmax, amax) == pytest.approx(reach_time_from_rest(d, vmax, amax))
    # Moving towards the point: sooner.
    assert reach_time(1.0, 2.0, 0.0, vmax, amax) == pytest.approx(0.75)  # 0.25 s cruise, 0.5 s brake
    assert reach_time(0.25, 1.0, 0.0, vmax, amax) == pytest.approx((2 * math.sqrt(1.5) - 1.0) / 4)
    # Too fast to stop there: brake past it (0.5 m), come back 0.25 m.
    assert reach_time(0.25, 2.0, 0.0, vmax, amax) == pytest.approx(0.5 + 0.5)
    # Moving away: stop (0.5 s, 0.5 m further), then 0.75 m from rest.
    assert reach_time(0.25, -2.0, 0.0, vmax, amax) == pytest.approx(0.5 + 2 * math.sqrt(0.75 / 4))
    # Velocity across the line has to be shed as well.
    assert reach_time(0.0, 0.0, 2.0, vmax, amax) == pytest.approx(0.5)
    assert reach_time(0.0, 0.0, -2.0, vmax, amax) == pytest.approx(0.5)
    assert reach_time(3.0, 0.0, 1.0, vmax, amax) == pytest.approx(2.0)
    # Monotone in the distance, whatever the velocity.
    # (Not when already moving towards it: a nearer point may need a stop and a way back.)
    for va, vc in ((0.0, 0.0), (-1.5, 0.0), (0.0, 1.0), (-1.0, 1.0)):
        times = [reach_time(0.1 * k, va, vc, vmax, amax) for k in range(40)]
        assert all(b >= a - 1e-12 for a, b in itertools.pairwise(times)), (va, vc)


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


MEASURES = ("cycle", "horizon")


def collect(cfg, processes, name: str, trials: int, seed: int):
    """(free, collision, cut short) cycle errors of ``name`` at its largest budget.

    free / collision: whole-window cycles without / with an impending collision in their
    class; cut short: free cycles whose window the trial's end (or the goalie's first touch,
    after which the ball's path is the goalie's doing) cut short.
    """
    budget = max(processes[name].budgets_ms)
    free, collision, cut = [], [], []
    for i in range(trials):
        result = run_trial(cfg, seeding.trial_seed(seed, 0, i), FixedSelector(name, budget), processes)
        touch = next((e.step for e in result.events if e.kind == "robot"), None)
        end = result.duration_s if touch is None else (touch + 1) * W.dt
        window = cfg.processes.cycle_period if cfg.evaluation.measure == "cycle" else cfg.evaluation.horizon_s
        for c in result.cycles:
            pc = PAPER_LAYOUT.problem_class(c.problem_class)
            if pc["wall"] or pc["object"]:
                collision.append(c.error)
            else:
                (free if c.t + window <= end + 1e-9 else cut).append(c.error)
    return np.array(free), np.array(collision), np.array(cut)


@pytest.fixture(scope="module")
def errors(processes):
    """Per measure ("cycle": the paper's, at the 200 ms cycle end; "horizon": over the next 1 s)."""
    return {
        m: {
            name: collect(CFG.replace("evaluation", measure=m), processes, name, 40, seed=41)
            for name in PROCESS_NAMES
        }
        for m in MEASURES
    }


def test_error_is_near_zero_without_a_collision_ahead(errors):
    """Between collisions every process knows the ball's motion: it rolls straight and slows.
    Scored where the paper scores it, at the end of the cycle (a 1 s horizon often reaches past
    the class's lookahead to a collision)."""
    for name, (free, _, _) in errors["cycle"].items():
        assert len(free) > 120  # enough collision-free cycles (how many depends on the lookahead)
        assert free.mean() < 1e-3, name
        assert free.max() < 0.01, name


def test_a_cycle_cut_short_is_scored_where_the_ball_is_when_the_trial_ends(errors):
    """The last cycle, cut short at the goal mouth or the goalie, is scored at that moment: a
    prediction with no collision ahead is as good there as anywhere (the touch step itself may
    already carry a little of the goalie's impulse)."""
    for name, (_, _, cut) in errors["cycle"].items():
        assert len(cut) > 20
        assert cut.max() < 0.01, (name, np.sort(cut)[-5:])


def test_more_knowledge_predicts_collisions_better(errors):
    """Over cycles with an impending wall or object collision: quantitative < qualitative < binary,
    on either measure. Quantitative knowledge is approximate (its nearest element's outcome, about
    15% velocity error at 300 elements), so its lead over the sign calculus is smaller than
    qualitative's over binary."""
    for measure in MEASURES:
        coll = {name: e[1] for name, e in errors[measure].items()}
        assert all(len(v) > 200 for v in coll.values())
        q, ql, b = coll["quantitative"].mean(), coll["qualitative"].mean(), coll["binary"].mean()
        assert q < ql < b, (measure, q, ql, b)
        assert ql < 0.5 * b, (measure, ql, b)


def test_more_quantitative_elements_predict_collisions_better(knowledge, errors):
    """The same process with the first 100 of its 300 elements predicts worse: how near the
    nearest element is decides how accurate the prediction is."""
    few = build_processes(CFG, dataclasses.replace(knowledge, quantitative_elements=100))
    assert few["quantitative"].elements == 100
    for measure in MEASURES:
        cfg = CFG.replace("evaluation", measure=measure)
        fewer = collect(cfg, few, "quantitative", 40, seed=41)[1]
        more = errors[measure]["quantitative"][1]
        assert len(fewer) > 200
        assert more.mean() < 0.8 * fewer.mean(), (measure, more.mean(), fewer.mean())


def test_quantitative_collision_response_error_falls_with_more_elements(knowledge):
    """On collisions it has never seen (another knowledge seed's), the stored-outcome prediction
    is off by about 15% of the outgoing velocity at 300 elements, and by more with fewer."""
    held_out = acquire(W, P, KnowledgeConfig(seed=CFG.knowledge.seed + 1)).quantitative_cases
    assert not set(held_out) & set(knowledge.quantitative_cases)
    relative = {}
    for n in (30, 100, 300):
        proc = QuantitativeProcess(W, P, dataclasses.replace(knowledge, quantitative_elements=n))
        assert proc.elements == n
        relative[n] = mean_relative_error(proc.respond, held_out)
    assert 0.02 < relative[300] < 0.25, relative  # approximate knowledge, not the exact reflection law
    assert relative[300] < 0.8 * relative[100] and relative[100] < 0.8 * relative[30], relative
    # An element it has stored is answered with that element's own outcome.
    proc = QuantitativeProcess(W, P, knowledge)
    for c in knowledge.quantitative_cases[:50]:
        assert proc.respond(c.velocity, c.normal, c.kind) == pytest.approx(c.result, abs=1e-9)


def test_larger_budgets_are_no_worse_on_the_same_cycles(processes):
    for name in ("qualitative", "quantitative"):
        budgets = processes[name].budgets_ms
        by_budget: dict[float, list[float]] = {b: [] for b in budgets}
        for i in range(25):
            seed = seeding.trial_seed(42, 0, i)
            result = run_trial(CFG, seed, FixedSelector(name, budgets[-1]), processes, score_all_budgets=True)
            for s in result.samples:
                pc = PAPER_LAYOUT.problem_class(s.problem_class)
                if pc["wall"] or pc["object"]:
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


def test_a_world_that_never_gives_a_collision_is_one_line_not_a_hang() -> None:
    """Knowledge balls too slow to reach a wall or a player (a valid configuration): acquisition
    gives up after BARREN_RUNS runs in a row that met nothing, naming why, instead of drawing
    balls forever (the command hung before)."""
    from delibctl.deliberation.knowledge import BARREN_RUNS

    barren = KnowledgeConfig(seed=DEFAULT.knowledge.seed, speed_min=0.001, speed_max=0.001)
    said = (f"knowledge: {BARREN_RUNS:,} ball runs in a row met no wall or player "
            r"\(0 of the 300 collisions .* knowledge speeds 0.001-0.001 m/s\)")
    with pytest.raises(ValueError, match=said):
        acquire(DEFAULT.world, DEFAULT.processes, barren)
