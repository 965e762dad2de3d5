"""The science of issue 10, checked on fixed batches: what the paper and our ceiling claim.

Trials are deterministic for their seed, so every count below is a fixed number; the margins
are what the claim says (an order), not a fit to today's counts.
"""

from __future__ import annotations

import numpy as np
import pytest

from delibctl import evaluation, seeding
from delibctl.config import DEFAULT, WorldConfig
from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.selectors import SelectionRule
from delibctl.deliberation import PROCESS_NAMES, build_processes
from delibctl.experiments.runs import TRAIN_STREAM, RunPlan, all_arms, execute, make_selector
from delibctl.trial import run_trial
from delibctl.world import ceiling
from delibctl.world.field import Scenario, draw_scenario, goalie_box, guard_position
from delibctl.world.forecast import forecast
from delibctl.world.simulator import World

BATCH = 150  # trials of the fixed batch (seed 2024, evaluation stream 1)


@pytest.fixture(scope="module")
def processes():
    return build_processes(DEFAULT)


def batch(selector: str, processes, n: int = BATCH, cfg=DEFAULT, profiles=None, budget_ms=None):
    plan = RunPlan(kind="evaluate", selector=selector, seed=2024, stream=1, trials=n, budget_ms=budget_ms,
                   rule=SelectionRule("tolerance", cfg.learning.tolerance))
    sel = make_selector(plan, cfg, processes, profiles if profiles is not None else ProfileTable())
    return [run_trial(cfg, plan.seed_of(i), sel, processes) for i in range(n)]


TRAINING = 60  # trials per process of the fixed training batch (seed 2024's training stream)


@pytest.fixture(scope="module")
def trained():
    """The profiles experiment 1 learns from a fixed training batch under the default config."""
    profiles = ProfileTable()
    for process in PROCESS_NAMES:
        plan = RunPlan(kind="train", selector=process, seed=2024, stream=TRAIN_STREAM, trials=TRAINING)
        for _ in execute(plan, DEFAULT, profiles, range(TRAINING)):
            pass
    return profiles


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


# -- the ceiling is the exact reachable set: an independent check at every physics step ---------


def touchable_at_some_step(w: WorldConfig, scenario: Scenario) -> bool:
    """Independently of world/ceiling.py: step the robot-free world 1 ms at a time (with its own
    end rule) and ask, at each step, whether some point of the goalie's box (docs/decisions.md)
    is within ``D(t)`` of the guard position and within the contact radius of the ball."""
    world = World(w, scenario, with_robot=False)
    rows: list[tuple[float, ...]] = []
    while not world.done:
        world.advance_recording(round(w.control_period / w.dt), rows)
    t, ball = np.array([r[0] for r in rows]), np.array([(r[1], r[2]) for r in rows])
    vmax, amax = w.robot_max_speed, w.robot_max_acceleration
    reach = np.where(t <= vmax / amax, amax * t * t / 2, vmax * t - vmax * vmax / (2 * amax))
    guard = np.broadcast_to(np.array(guard_position(w)), ball.shape)
    contact = np.full(len(t), w.robot_radius + w.ball_radius)
    box = (w.robot_radius, w.field_width - w.robot_radius, w.goal_depth + w.robot_radius,
           w.goal_depth + w.defence_band)
    return bool(box_and_discs_share_a_point(box, (guard, reach), (ball, contact)).any())


Disc = tuple[np.ndarray, np.ndarray]  # centres (n, 2) and radii (n,): one disc per instant


def box_and_discs_share_a_point(box, first: Disc, second: Disc, tol: float = 1e-9) -> np.ndarray:
    """Per instant, whether the box and the two discs have a common point.

    If they do, the leftmost point of what they share is a box corner, a disc's leftmost point,
    a crossing of the two circles or a crossing of a circle with an edge's line (where the
    leftmost part is a piece of the box's left edge, its lowest end, again one of these): so
    they do iff one of those candidates lies in all three."""
    x_lo, x_hi, y_lo, y_hi = box
    candidates = [np.broadcast_to(np.array(corner), first[0].shape)
                  for corner in ((x_lo, y_lo), (x_lo, y_hi), (x_hi, y_lo), (x_hi, y_hi))]
    for centre, r in (first, second):
        candidates.append(centre - np.stack([r, 0 * r], axis=1))
        for axis, line in ((0, x_lo), (0, x_hi), (1, y_lo), (1, y_hi)):
            half = np.sqrt(np.maximum(r * r - (line - centre[:, axis]) ** 2, 0.0))
            for sign in (-1.0, 1.0):
                q = np.empty_like(centre)
                q[:, axis], q[:, 1 - axis] = line, centre[:, 1 - axis] + sign * half
                candidates.append(q)
    candidates += circle_crossings(first, second)
    shared = np.zeros(len(first[1]), dtype=bool)
    for q in candidates:
        shared |= ((q[:, 0] >= x_lo - tol) & (q[:, 0] <= x_hi + tol) & (q[:, 1] >= y_lo - tol)
                   & (q[:, 1] <= y_hi + tol) & (np.hypot(*(q - first[0]).T) <= first[1] + tol)
                   & (np.hypot(*(q - second[0]).T) <= second[1] + tol))
    return shared


def circle_crossings(first: Disc, second: Disc) -> list[np.ndarray]:
    """The two points where the circles cross (where they do not: two points of the chord's line)."""
    (c1, r1), (c2, r2) = first, second
    apart = c2 - c1
    d = np.maximum(np.hypot(apart[:, 0], apart[:, 1]), 1e-12)
    along = (r1**2 - r2**2 + d**2) / (2 * d)  # from the first centre to the chord
    half = np.sqrt(np.maximum(r1**2 - along**2, 0.0))
    u = apart / d[:, None]
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    return [c1 + along[:, None] * u + sign * half[:, None] * normal for sign in (-1.0, 1.0)]


CEILING_BATCH = 200  # robot-free scenes of the fixed batch's seeds (seed 2024, evaluation stream 1)


@pytest.fixture(scope="module")
def scenes():
    """(forecast, touchable at some 1 ms step) of each scene of the ceiling's batch."""
    w = DEFAULT.world
    out = []
    for i in range(CEILING_BATCH):
        seed = seeding.trial_seed(2024, 1, i)
        scenario = draw_scenario(w, seed, seeding.rng(seed, 0))
        out.append((forecast(w, scenario), touchable_at_some_step(w, scenario)))
    return out


def ceiling_against_the_1ms_check(scenes, *, with_contacts: bool = True) -> tuple[int, int]:
    """(trials the 1 ms check finds touchable that the ceiling calls out of reach, how many more
    trials the ceiling calls reachable than the 1 ms check)."""
    w = DEFAULT.world
    missed = over = 0
    for truth, touchable in scenes:
        if with_contacts:
            bound = ceiling.reachable(truth.positions, truth.tick, w, truth.contacts, truth.end_time)
        else:
            bound = ceiling.reachable(truth.positions, truth.tick, w)
        missed += touchable and not bound
        over += bound and not touchable
    return missed, over


def test_the_ceiling_is_the_exact_reachable_set_to_within_half_a_point(scenes):
    """Sound: no trial the 1 ms check finds touchable is called out of reach (with the path's
    contacts, as trials compute it, or without them, where any interval may hold a bounce).
    Tight: with the contacts, the ceiling calls at most 0.5% of the trials reachable beyond
    the 1 ms check's."""
    missed, over = ceiling_against_the_1ms_check(scenes)
    assert missed == 0
    assert over <= 0.005 * len(scenes)
    assert ceiling_against_the_1ms_check(scenes, with_contacts=False)[0] == 0
    # The batch has both kinds of scene, so neither claim holds vacuously.
    touchable = sum(t for _, t in scenes)
    assert 0 < touchable < len(scenes)


def test_a_loosened_ceiling_is_caught(scenes, monkeypatch):
    """The tightness check above fails for a ceiling 0.5 m more generous in contact radius."""
    real = ceiling.contact_radius
    monkeypatch.setattr(ceiling, "contact_radius", lambda w: real(w) + 0.5)
    missed, over = ceiling_against_the_1ms_check(scenes)
    assert missed == 0 and over > 0.005 * len(scenes)


def test_the_ceilings_distance_to_the_reachable_set_is_exact():
    """ceiling.segment_distance against brute force: the distance from a segment to the box
    cut by the reach disc, the least over dense samples of both, is never below it, and above
    it by no more than the samples' spacing."""
    w = DEFAULT.world
    box, guard = goalie_box(w), np.array(guard_position(w))
    rng = np.random.default_rng(7)
    on_segment = np.linspace(0.0, 1.0, 201)[:, None]
    for case in range(60):
        radius = rng.uniform(0.0, 0.4) if case % 2 else rng.uniform(0.4, 3.0)
        a = np.array([rng.uniform(-0.5, 4.5), rng.uniform(0.0, 2.5)])
        b = a + (rng.normal(0.0, 0.05, 2) if case % 3 else 0.0)  # short, or a single point
        exact = ceiling.segment_distance(a[None], b[None], np.array([radius]), box, tuple(guard))[0]
        sampled = a + on_segment * (b - a)
        if in_reach_region(sampled, box, guard, radius).any():
            brute = 0.0
        else:  # outside: the nearest point of the region is on its boundary
            boundary = reach_region_boundary(box, guard, radius)
            brute = np.sqrt(((sampled[:, None, :] - boundary[None, :, :]) ** 2).sum(axis=2)).min()
        assert exact <= brute + 1e-9
        assert brute <= exact + 2e-3  # the samples: at most 1 mm apart, at most 0.5 mm along the segment


def in_reach_region(points: np.ndarray, box, guard: np.ndarray, radius: float, tol: float = 0.0) -> np.ndarray:
    x_lo, x_hi, y_lo, y_hi = box
    return ((points[:, 0] >= x_lo - tol) & (points[:, 0] <= x_hi + tol) & (points[:, 1] >= y_lo - tol)
            & (points[:, 1] <= y_hi + tol) & (np.hypot(*(points - guard).T) <= radius + tol))


def reach_region_boundary(box, guard: np.ndarray, radius: float) -> np.ndarray:
    """Points of the boundary of ``box ∩ disc(guard, radius)`` (the box's edges inside the disc,
    the circle inside the box) at most 1 mm apart, and the guard position (the whole region
    when the radius is 0)."""
    x_lo, x_hi, y_lo, y_hi = box
    angle = np.linspace(0.0, 2 * np.pi, max(int(2 * np.pi * radius / 1e-3), 8))
    circle = guard + radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    u = np.linspace(0.0, 1.0, 4000)
    edges = [np.stack([x_lo + u * (x_hi - x_lo), np.full_like(u, y)], axis=1) for y in (y_lo, y_hi)]
    edges += [np.stack([np.full_like(u, x), y_lo + u * (y_hi - y_lo)], axis=1) for x in (x_lo, x_hi)]
    points = np.vstack([circle, *edges, guard[None]])
    return points[in_reach_region(points, box, guard, radius, tol=1e-12)]


HORIZON = DEFAULT.replace("evaluation", measure="horizon")
PLAN = DEFAULT.replace("evaluation", measure="plan")


def test_the_oracle_is_the_virtual_best_on_the_evaluation_measure(processes):
    """Each cycle the oracle's arm has the least error, on the measure, of every arm (the
    horizon measure, re-derived here from a robot-free world; the plan measure below)."""
    cfg = HORIZON
    plan = RunPlan(kind="evaluate", selector="oracle", seed=2024, stream=1, trials=6)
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
    from delibctl import trial

    real = trial.evaluation.score
    monkeypatch.setattr(trial.evaluation, "score", lambda path, at, actual: -real(path, at, actual))
    plan = RunPlan(kind="evaluate", selector="oracle", seed=2024, stream=1, trials=3)
    sel = make_selector(plan, HORIZON, processes, ProfileTable())
    runs = [run_trial(HORIZON, plan.seed_of(i), sel, processes) for i in range(3)]
    monkeypatch.setattr(trial.evaluation, "score", real)
    assert max(worst_violation(HORIZON, r, processes) for r in runs) > 0.01


def plan_oracle_violation(processes, n: int = 6) -> tuple[float, int]:
    """Under the plan measure, with every arm scored beside the oracle's (score_all_arms): how
    much worse than the cycle's best arm the oracle's arm scored, at most, and the cycles seen.
    The trial scores every arm once its window has passed, on the same path and with the same
    plan in force the oracle judged by."""
    plan = RunPlan(kind="evaluate", selector="oracle", seed=2024, stream=1, trials=n, score_all_arms=True)
    sel = make_selector(plan, PLAN, processes, ProfileTable())
    worst, cycles = 0.0, 0
    for i in range(n):
        r = run_trial(PLAN, plan.seed_of(i), sel, processes, score_all_arms=True)
        by_cycle: dict[int, list] = {}
        for s in r.samples:
            by_cycle.setdefault(s.cycle, []).append(s)
        for samples in by_cycle.values():
            acting = next(s for s in samples if s.acted)
            worst = max(worst, acting.error - min(s.error for s in samples))
        cycles += len(by_cycle)
    return worst, cycles


def test_under_the_plan_measure_the_oracle_is_the_virtual_best_on_it(processes):
    worst, cycles = plan_oracle_violation(processes)
    assert worst <= 1e-9 and cycles > 20


def test_a_wrong_plan_oracle_is_caught(processes, monkeypatch):
    """The check above fails for an "oracle" that always takes the cheapest arm."""
    from delibctl import trial
    from delibctl.coordination.selectors import Choice

    def cheapest(self):
        every = [d for p in self.processes.values() for d in p.deliberate_all(self.scene, self.obs).values()]
        d = min(every, key=lambda d: d.modelled_ms)
        return Choice(d.process, d.budget_ms, "oracle"), d, every

    monkeypatch.setattr(trial.Cycle, "hindsight_best", cheapest)
    worst, _ = plan_oracle_violation(processes, 3)
    assert worst > 0.01


def off_centre_shot() -> Scenario:
    """A 6.5 m/s straight shot from the middle of the kick line at the goal mouth 0.6 m off its
    centre, no players: it crosses the guard line 0.58 m from the guard position, and the shadow
    point (on the line from the ball to the goal's centre) swings out to it only as the ball
    arrives, too late. A plan sends the goalie to the path itself. No collision is ahead, so
    every process's chain is conclusive and plans (binary's too). Its neighbours (6.25-6.75 m/s,
    0.55-0.65 m off centre) are intercepted by every process as well: not a knife edge."""
    w = DEFAULT.world
    gx, _ = guard_position(w)
    start, aim, speed = (gx, w.goal_depth + w.start_distance), (gx + 0.6, w.goal_depth), 6.5
    dx, dy = aim[0] - start[0], aim[1] - start[1]
    n = float(np.hypot(dx, dy))
    return Scenario(0, (), start, (dx / n * speed, dy / n * speed))


SHOOTERS = ["binary", "qualitative", "quantitative", "perfect"]


def shoot(processes, selector: str):
    sel = make_selector(RunPlan(kind="evaluate", selector=selector, seed=1, stream=1, trials=1), DEFAULT, processes, ProfileTable())
    return run_trial(DEFAULT, 1, sel, processes, scenario=off_centre_shot())


@pytest.mark.parametrize("selector", SHOOTERS)
def test_a_straight_shot_away_from_the_goalie_is_intercepted_by_its_plan(processes, selector):
    r = shoot(processes, selector)
    assert r.outcome == "intercepted" and r.touched and r.goal_bound and r.reachable
    assert r.plans  # the goalie acted on a plan (the test below: without one it concedes)


@pytest.mark.parametrize("selector", SHOOTERS)
def test_without_plans_the_same_shot_is_a_goal(processes, selector, monkeypatch):
    """Proof the test above tests planning: with every interception plan None (the processes'
    and perfect's), the sequencing layer's shadowing alone concedes the shot."""
    from delibctl import trial
    from delibctl.deliberation import base

    monkeypatch.setattr(base, "plan_interception", lambda *args, **kwargs: None)
    monkeypatch.setattr(trial, "plan_interception", lambda *args, **kwargs: None)
    r = shoot(processes, selector)
    assert r.outcome == "goal" and not r.touched and not r.plans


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


def test_the_coordinator_beats_always_binary_on_a_fixed_batch(processes, trained, results):
    """The paper's second control: the coordinator, choosing from the learnt profiles, intercepts
    clearly more than always choosing the fastest process (by 5 points or more)."""
    coordinated = batch("coordinated", processes, profiles=trained)
    assert interceptions(coordinated) >= interceptions(results["binary"]) + BATCH // 20


@pytest.fixture(scope="module")
def arm_interceptions(processes, results):
    """Every fixed arm's interceptions on the fixed batch. A process at its largest budget is
    the selector of that name unbudgeted (the same fixed choice, so the same trials): taken from
    ``results`` where it is there, not played again."""
    largest = {name: p.budgets_ms[-1] for name, p in processes.items()}
    return {arm: interceptions(results[arm[0]] if arm[0] in results and arm[1] == largest[arm[0]]
                               else batch(arm[0], processes, budget_ms=arm[1]))
            for arm in all_arms(processes)}


def spearman(x: list[float], y: list[float]) -> float:
    from scipy import stats

    return float(stats.spearmanr(x, y).statistic)


# slow: six more batches of the fixed scenes (~30 CPU-s on a slow host, the default suite's
# largest setup) for a claim known not to hold; run it with -m slow when the profile measure or
# the learning changes, which is when it could start to hold.
@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "an honest miss of issue 26 (docs/results.md): the default plan measure judges one decision with "
    "the plan in force around it, not what always choosing an arm does, and each process's Q is learnt "
    "on its own trials: on this batch the nine arms' pooled Q and their interceptions correlate at "
    "-0.29 (the horizon measure: -0.14 over the paper's seven). strict: it fails loudly once it holds."))
def test_the_profiles_rank_the_arms_as_their_interceptions_do(trained, arm_interceptions):
    """What the coordinator learns must point where the task rewards: over the arms, the order
    of the learnt Q (pooled over classes, less is better) follows the order of their
    interceptions on the same scenes (Spearman's rank correlation at least 0.5)."""
    arms = list(arm_interceptions)
    q = [trained.pooled(a).q for a in arms]
    assert spearman([-v for v in q], [arm_interceptions[a] for a in arms]) >= 0.5
