"""How fast is a trial, and how much of it is physics?

Reports, for the quantitative selector (FixedSelector("quantitative", 100 ms)):

1. trials per second of ``run_trial``;
2. per seed, the ratio of a full trial's wall time to bare ``space.step`` of the same scene (the
   World built for the same seed, stepped the same number of steps the trial ran, in the same
   process; best of several repeats, the two measurements interleaved);
3. how the time of ``run_trial`` splits: physics (``World.advance``) against perception,
   deliberation, sequencing and the rest, by timing the calls.

Run:  python benchmarks/bench_trial.py [--trials 30] [--repeats 5] [--seed 1]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.deliberation.base import DeliberativeProcess
from delibctl.perception import Preprocessor
from delibctl.sequencing import Sequencer
from delibctl.trial import run_trial
from delibctl.world.field import draw_scenario
from delibctl.world.simulator import World


def time_trial(seed: int, selector, processes) -> tuple[float, int]:
    start = time.perf_counter()
    result = run_trial(DEFAULT, seed, selector, processes)
    return time.perf_counter() - start, result.steps


def time_bare(seed: int, steps: int) -> float:
    """``space.step`` alone, the trial's scene (same seed), the trial's number of steps."""
    w = DEFAULT.world
    world = World(w, draw_scenario(w, seed, seeding.rng(seed, 0)))
    step, dt = world.space.step, w.dt
    start = time.perf_counter()
    for _ in range(steps):
        step(dt)
    return time.perf_counter() - start


def split(seeds: list[int], selector, processes) -> dict[str, float]:
    """Seconds spent in each part of run_trial over ``seeds`` (wrapping the parts' methods)."""
    spent: dict[str, float] = defaultdict(float)
    patched = [
        (World, "advance", "physics (World.advance)"),
        (World, "advance_controlled", "physics + control ticks (advance_controlled)"),
        (World, "__init__", "scene setup (World())"),
        (Preprocessor, "classify", "perception (classify)"),
        (DeliberativeProcess, "deliberate", "deliberation (predict + plan)"),
        (Sequencer, "tick", "sequencing (tick)"),
        (World, "drive", "drive setpoint"),
        (World, "observe", "observe"),
    ]
    originals = []
    for cls, name, label in patched:
        original = getattr(cls, name)
        originals.append((cls, name, original))

        def wrapper(*args, __f=original, __label=label, **kwargs):
            t0 = time.perf_counter()
            try:
                return __f(*args, **kwargs)
            finally:
                spent[__label] += time.perf_counter() - t0

        setattr(cls, name, wrapper)
    try:
        start = time.perf_counter()
        for seed in seeds:
            run_trial(DEFAULT, seed, selector, processes)
        total = time.perf_counter() - start
    finally:
        for cls, name, original in originals:
            setattr(cls, name, original)
    spent["rest (trial loop, scoring, setup)"] = total - sum(spent.values())
    spent["total"] = total
    return dict(spent)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    processes = build_processes(DEFAULT)  # knowledge acquisition is not part of a trial
    selector = FixedSelector("quantitative", 100.0)
    seeds = [seeding.trial_seed(args.seed, 0, i) for i in range(args.trials)]
    for seed in seeds[:3]:  # warm up caches and the allocator
        run_trial(DEFAULT, seed, selector, processes)

    gc.collect()
    best_trial = {s: float("inf") for s in seeds}
    best_bare = {s: float("inf") for s in seeds}
    steps: dict[int, int] = {}
    for _ in range(args.repeats):
        for seed in seeds:  # interleaved: trial, then bare physics of the same scene
            t, n = time_trial(seed, selector, processes)
            steps[seed] = n
            best_trial[seed] = min(best_trial[seed], t)
            best_bare[seed] = min(best_bare[seed], time_bare(seed, n))

    print(f"delibctl trial benchmark: quantitative selector (100 ms), {args.trials} trials, "
          f"best of {args.repeats} repeats, dt = {DEFAULT.world.dt * 1000:g} ms")
    print()
    print(f"{'trial':>5} {'steps':>6} {'run_trial ms':>13} {'space.step ms':>14} {'ratio':>6} {'us/step':>8}")
    shown = seeds if len(seeds) <= 12 else seeds[:10]
    for i, seed in enumerate(shown):
        print(f"{i:>5} {steps[seed]:>6} {best_trial[seed] * 1000:>13.2f} {best_bare[seed] * 1000:>14.2f} "
              f"{best_trial[seed] / best_bare[seed]:>6.2f} {best_bare[seed] / steps[seed] * 1e6:>8.2f}")
    if len(shown) < len(seeds):
        print(f"{'...':>5}")
    total_trial = sum(best_trial.values())
    total_bare = sum(best_bare.values())
    total_steps = sum(steps.values())
    ratios = [best_trial[s] / best_bare[s] for s in seeds]
    print(f"{'all':>5} {total_steps:>6} {total_trial * 1000:>13.2f} {total_bare * 1000:>14.2f} "
          f"{total_trial / total_bare:>6.2f} {total_bare / total_steps * 1e6:>8.2f}")
    print()
    print(f"trials per second (quantitative): {len(seeds) / total_trial:8.1f}")
    print(f"simulated seconds per wall second: {total_steps * DEFAULT.world.dt / total_trial:8.1f}")
    print(f"run_trial / bare space.step: total {total_trial / total_bare:.2f}, "
          f"median per trial {statistics.median(ratios):.2f}, "
          f"range {min(ratios):.2f} .. {max(ratios):.2f}")
    print()
    parts = split(seeds, selector, processes)
    total = parts.pop("total")
    print(f"where run_trial's time goes ({args.trials} trials, timed by wrapping each part; "
          f"the wrappers add a little to every share):")
    for label, seconds in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f"  {label:<36} {seconds * 1000:9.1f} ms  {seconds / total:6.1%}")
    print(f"  {'total':<36} {total * 1000:9.1f} ms")


if __name__ == "__main__":
    main()
