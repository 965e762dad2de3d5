"""Physics steps per stored trial step: a touched trial's forecast re-run against continued.

A trial whose goalie touches the ball needs the robot-free path after the touch (goal_bound, the
reachability ceiling, the plan measure's last windows). It used to re-run the scene without the
goalie from its start; now it continues from a snapshot of the world taken at the control tick
before the touch (World.snapshot and World.robot_free, world/forecast.py's after_touch). Both give the same trial,
field for field but their compute times (checked here on every trial, and in tests/test_world.py).

On a fixed set of trials (the three processes at their largest budgets, ``--trials`` each, trial
seeds from ``--seed``), each run both ways in the same process, the ways alternating:

* pymunk steps taken per trial step stored: (the trials' own steps + the robot-free forecasts'
  steps) / the trials' own steps (``TrialResult.steps``, what the store keeps);
* the snapshots taken (World.snapshot), and the wall time of the set, best of ``--repeats``.

"before" is the re-run from the scene's start (the snapshots switched off: ``touch_watch`` 0, so
after_touch falls back to it), "after" the continuation.

Run:  python benchmarks/bench_forecast.py [--trials 40] [--repeats 3] [--seed 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from delibctl import seeding, trial
from delibctl.config import DEFAULT
from delibctl.coordination.selectors import FixedSelector
from delibctl.deliberation import build_processes
from delibctl.trial import TrialResult, run_trial
from delibctl.world.simulator import Snapshot, World


@contextmanager
def counting(counts: dict[str, int]) -> Iterator[None]:
    """Count the robot-free forecasts' steps (World.advance_tracking) and the snapshots taken."""
    tracking, taking = World.advance_tracking, World.snapshot

    def advance_tracking(self: World, tick_steps: int, positions: list[Any]) -> None:
        before = self.steps
        tracking(self, tick_steps, positions)
        counts["forecast"] += self.steps - before

    def snapshot(self: World) -> Snapshot | None:
        counts["snapshots"] += 1
        return taking(self)

    World.advance_tracking, World.snapshot = advance_tracking, snapshot  # type: ignore[method-assign]
    try:
        yield
    finally:
        World.advance_tracking, World.snapshot = tracking, taking  # type: ignore[method-assign]


@contextmanager
def rerun() -> Iterator[None]:
    """The way before: no snapshots, so every touched trial re-runs its forecast from the start."""
    watch = trial.touch_watch
    trial.touch_watch = lambda w, scenario: 0.0  # type: ignore[assignment]
    try:
        yield
    finally:
        trial.touch_watch = watch


def content(result: TrialResult) -> TrialResult:
    """The trial without its measured compute times (the only fields that differ run to run)."""
    return replace(result, cycles=tuple(replace(c, wall_ms=0.0) for c in result.cycles),
                   samples=tuple(replace(s, wall_ms=0.0) for s in result.samples))


def run_set(jobs: list[tuple[int, FixedSelector]], processes: dict[str, Any]) -> tuple[list[TrialResult], float]:
    start = time.perf_counter()
    results = [run_trial(DEFAULT, seed, selector, processes) for seed, selector in jobs]
    return results, time.perf_counter() - start


def measure(ways: dict[str, Callable[[], Any]], jobs: list[tuple[int, FixedSelector]], processes: dict[str, Any],
            repeats: int) -> dict[str, tuple[list[TrialResult], dict[str, int], float]]:
    """Per way: the trials, the steps and snapshots counted, the best wall time (the ways alternating)."""
    out: dict[str, tuple[list[TrialResult], dict[str, int], float]] = {}
    for label, way in ways.items():
        counts = {"forecast": 0, "snapshots": 0}
        with way(), counting(counts):
            results, _ = run_set(jobs, processes)
        out[label] = (results, counts, float("inf"))
    for _ in range(repeats):
        for label, way in ways.items():
            with way():
                wall = run_set(jobs, processes)[1]
            results, counts, best = out[label]
            out[label] = (results, counts, min(best, wall))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    processes = build_processes(DEFAULT)  # knowledge acquisition is not part of a trial
    jobs = [(seeding.trial_seed(args.seed, 0, i), FixedSelector(name, max(p.budgets_ms)))
            for name, p in processes.items() for i in range(args.trials)]

    ways = measure({"before": rerun, "after": nullcontext}, jobs, processes, args.repeats)
    before, after = ways["before"], ways["after"]
    if [content(r) for r in before[0]] != [content(r) for r in after[0]]:
        sys.exit("error: the continued forecasts changed a trial")
    stored = sum(r.steps for r in after[0])
    touched = sum(r.touched for r in after[0])
    print(f"delibctl forecast benchmark: {len(jobs)} trials ({args.trials} per process at its largest budget, "
          f"seed {args.seed}), {touched} touched; every trial equal both ways")
    print(f"{'':<10} {'forecast steps':>15} {'snapshots':>7} {'steps per stored step':>22} {'wall s':>8}")
    for label, (_, counts, wall) in (("before", before), ("after", after)):
        print(f"{label:<10} {counts['forecast']:>15} {counts['snapshots']:>9} "
              f"{(stored + counts['forecast']) / stored:>22.3f} {wall:>8.2f}")
    print(f"after / before: physics steps {(stored + after[1]['forecast']) / (stored + before[1]['forecast']):.3f}, "
          f"wall time {after[2] / before[2]:.3f}")


if __name__ == "__main__":
    main()
