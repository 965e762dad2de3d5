"""The science of issue 10, checked on fixed batches: what the paper and our ceiling claim.

Trials are deterministic for their seed, so every count below is a fixed number; the margins
are what the claim says (an order), not a fit to today's counts.
"""

from __future__ import annotations


import numpy as np
import pytest

from delibctl import evaluation
from delibctl.config import DEFAULT
from delibctl.coordination.profiles import ProfileTable
from delibctl.deliberation import build_processes
from delibctl.experiments.runs import RunPlan, make_selector
from delibctl.trial import run_trial
from delibctl.world import ceiling
from delibctl.world.forecast import forecast
from delibctl.world.layout import Scenario, guard_position

BATCH = 150  # trials of the fixed batch (seed 2024, evaluation stream 1)


@pytest.fixture(scope="module")
def processes():
    return build_processes(DEFAULT)


def batch(selector: str, processes, n: int = BATCH, cfg=DEFAULT):
    plan = RunPlan("evaluate", selector, 2024, 1, n)
    sel = make_selector(plan, cfg, processes, ProfileTable())
    return [run_trial(cfg, plan.seed_of(i), sel, processes) for i in range(n)]


@pytest.fixture(scope="module")
def results(processes):
    return {name: batch(name, processes) for name in ("perfect", "quantitative", "binary", "oracle")}


def interceptions(rs) -> int:
    return sum(r.intercepted for r in rs)


def test_perfect_beats_quantitative_and_binary(results):
    perfect, quant, binary = (interceptions(results[k]) for k in ("perfect", "quantitative", "binary"))
    # Perfect prediction at no cost is far ahead of any approximate predictor (>= 10 points).
    assert perfect >= quant + BATCH // 10
    assert perfect >= binary + BATCH // 10


def test_quantitative_predicts_better_than_binary_and_with_its_latency_removed_intercepts_more(results):
    """The accuracy side of the paper's trade-off. At its full 100 ms the latency eats much of
    quantitative's advantage in interceptions (the cost side, which the coordinator trades);
    with the time model's costs set to zero, accuracy alone decides, and it is ahead."""
    def mean_error(rs):
        return float(np.mean([s.error for r in rs for s in r.samples]))

    assert mean_error(results["quantitative"]) < mean_error(results["binary"])
    free = DEFAULT.replace("processes", overhead_ms=0.0, ms_per_element=1e-9)
    procs = build_processes(free)
    quant, binary = (interceptions(batch(k, procs, cfg=free)) for k in ("quantitative", "binary"))
    assert quant >= binary + BATCH // 20


def test_the_reachability_ceiling_bounds_every_touch(results, processes):
    """Every touch any selector made satisfies the ceiling's test on the robot-free path."""
    w = DEFAULT.world
    for rs in (results["perfect"], results["binary"]):
        for r in rs:
            truth = forecast(w, r.scenario)
            bound = ceiling.reachable(truth.positions, truth.tick, w, truth.contacts, truth.end_time)
            assert r.reachable == bound or r.touched  # touched trials are marked reachable directly
            if r.touched:
                assert bound, f"trial {r.seed} touched a ball the ceiling calls out of reach"
            assert r.goal_bound == (truth.outcome == "goal")
    ceiling_count = sum(r.reachable for r in results["perfect"])
    assert ceiling_count >= interceptions(results["perfect"])


def test_ceiling_calls_a_ball_far_from_the_goalie_out_of_reach_and_a_shot_at_it_reachable():
    w = DEFAULT.world
    gx, gy = guard_position(w)
    far = [(0.3, 4.5 - 0.01 * i) for i in range(100)]  # stays 2.5 m and more from the goalie's box
    assert not ceiling.reachable(far, w.control_period, w)
    at_goalie = [(gx, 4.3 - 0.07 * i) for i in range(60)]  # 7 m/s straight at the guard position
    assert ceiling.reachable(at_goalie, w.control_period, w)


def test_the_oracle_is_the_virtual_best_on_the_evaluation_measure(processes):
    """Each cycle the oracle's arm has the least error, on the measure, of every arm."""
    cfg = DEFAULT
    plan = RunPlan("evaluate", "oracle", 2024, 1, 6)
    sel = make_selector(plan, cfg, processes, ProfileTable())
    checked = 0
    for i in range(6):
        r = run_trial(cfg, plan.seed_of(i), sel, processes)
        assert worst_violation(cfg, r, processes) <= 1e-9
        checked += len(r.cycles)
    assert checked > 20


def worst_violation(cfg, result, processes) -> float:
    """How much worse than the best arm the oracle's choice was, over the trial's cycles.

    Until the touch the ball's path is the robot-free one, so a robot-free world stepped to
    each cycle's start observes exactly what the oracle saw.
    """
    from delibctl.world.scene import Scene
    from delibctl.world.simulator import World

    truth = forecast(cfg.world, result.scenario)
    world = World(cfg.world, result.scenario, with_robot=False)
    scene = Scene(world.space, cfg.world.ball_radius)
    worst = 0.0
    for c in result.cycles:
        world.advance(int(round(c.t / cfg.world.dt)) - world.steps)
        obs = world.observe()
        at = evaluation.offsets(cfg.evaluation, cfg.processes.cycle_period, truth.end_time - c.t)
        errors = {}
        for proc in processes.values():
            for d in proc.deliberate_all(scene, obs).values():
                errors[(d.process, d.budget_ms)] = evaluation.score(d.trajectory, at, lambda dt: truth.at(c.t + dt))
        worst = max(worst, errors[(c.process, c.budget_ms)] - min(errors.values()))
    return worst


def test_an_inverted_oracle_is_caught(processes, monkeypatch):
    """The check above fails for an oracle that picks the worst arm instead of the best."""
    import delibctl.trial as trial

    real = trial.evaluation.score
    monkeypatch.setattr(trial.evaluation, "score", lambda path, at, actual: -real(path, at, actual))
    plan = RunPlan("evaluate", "oracle", 2024, 1, 3)
    sel = make_selector(plan, DEFAULT, processes, ProfileTable())
    runs = [run_trial(DEFAULT, plan.seed_of(i), sel, processes) for i in range(3)]
    monkeypatch.setattr(trial.evaluation, "score", real)
    assert max(worst_violation(DEFAULT, r, processes) for r in runs) > 0.01


@pytest.mark.parametrize("process", ["binary", "qualitative", "quantitative"])
def test_a_straight_shot_at_the_goalie_is_intercepted(processes, process):
    w = DEFAULT.world
    gx, gy = guard_position(w)
    shot = Scenario(0, (), (gx + 0.3, 4.3), (-0.3 / 4.3 * 7.0, -7.0))
    plan = RunPlan("evaluate", process, 1, 1, 1)
    sel = make_selector(plan, DEFAULT, processes, ProfileTable())
    r = run_trial(DEFAULT, 1, sel, processes, scenario=shot)
    assert r.outcome == "intercepted" and r.touched and r.goal_bound and r.reachable


def test_a_touch_followed_by_a_goal_is_not_an_interception(results):
    """A ball that deflects off the goalie into the goal within confirm_s is a goal conceded;
    one that does not is an interception, whatever happens after the window."""
    w = DEFAULT.world
    window = int(round(w.confirm_s / w.dt))
    deflected = 0
    for rs in results.values():
        for r in rs:
            touches = [e.step for e in r.events if e.kind == "robot"]
            goals = [e.step for e in r.events if e.kind == "goal"]
            assert r.touched == bool(touches)
            if not touches:
                continue
            if goals:  # the trial ends at the goal: it can only come within the window
                assert goals[0] - touches[0] <= window and r.outcome == "goal"
                deflected += 1
            else:
                assert r.outcome == "intercepted"
    assert deflected >= 1  # the rule was exercised on real trials of the fixed batch
