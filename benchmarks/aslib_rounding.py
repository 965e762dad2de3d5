"""How much a last-bit difference moves a selector's score on ASlib scenarios (docs/aslib.md,
seventh round).

The same code, seed and library versions gave BNSL-2016 0.836 on one machine and 0.863 on
another. This runs a selector twice per scenario and seed: as it is, and with every float64
``np.log10`` and ``np.log1p`` result (the log runtimes the learners fit) moved one ulp up
(``np.nextafter`` towards +inf), nothing else changed; and prints both gaps closed and their
difference. A difference of several hundredths says the scenario's score at one seed is decided
by rounding, so a design should be judged over seeds (and by how it narrows this spread), not
at one.

    python benchmarks/aslib_rounding.py ../shared/aslib --selector ensemble --presolve 0.1 --seeds 1

The nudged run is made in a child process (``--nudged``) so the patch never reaches the plain
run; the fold workers it forks inherit it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def nudge_logs() -> None:
    """Every later ``np.log10`` and ``np.log1p`` returns the next float64 above its result."""
    import numpy as np

    log10, log1p = np.log10, np.log1p

    def up(f: object) -> object:
        def nudged(x: object, *args: object, **kwargs: object) -> object:
            return np.nextafter(f(x, *args, **kwargs), np.inf)  # type: ignore[operator]
        return nudged

    np.log10, np.log1p = up(log10), up(log1p)  # type: ignore[assignment]


def gaps(folder: Path, names: list[str], selector: str, seeds: list[int], presolve: float,
         jobs: int) -> dict[int, dict[str, float]]:
    """Per seed, each scenario's gap closed with ``selector``, in this process (each scenario
    read once for all the seeds, as bench_aslib reads them)."""
    sys.path.insert(0, str(HERE))
    from bench_aslib import built

    from delibctl.aslib.scenario import read_scenario
    from delibctl.aslib.select import evaluate
    from delibctl.registry import LEARNERS

    scenarios = {name: read_scenario(folder / name) for name in names}
    out: dict[int, dict[str, float]] = {}
    for seed in seeds:
        out[seed] = {}
        for name, sc in scenarios.items():
            result = evaluate(sc, built(LEARNERS, selector), seed=seed, jobs=jobs, presolve=presolve)
            out[seed][name] = float("nan") if result.gap_closed is None else float(result.gap_closed)  # None: SBS = VBS
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a folder of ASlib scenario folders")
    parser.add_argument("--selector", default="ensemble")
    parser.add_argument("--presolve", type=float, default=0.0, metavar="F")
    parser.add_argument("--seeds", default="1", help="comma-separated seeds")
    parser.add_argument("--only", default="", help="comma-separated scenario names")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--nudged", action="store_true", help=argparse.SUPPRESS)  # the child's run
    args = parser.parse_args()
    names = sorted(p.name for p in args.folder.iterdir() if (p / "description.txt").exists()
                   and (not args.only or p.name in args.only.split(",")))
    seeds = [int(s) for s in args.seeds.split(",") if s]
    if args.nudged:
        nudge_logs()
        print(json.dumps(gaps(args.folder, names, args.selector, seeds, args.presolve, args.jobs)))
        return 0
    child = subprocess.run([sys.executable, __file__, *sys.argv[1:], "--nudged"], capture_output=True, text=True,
                           check=False)
    if child.returncode != 0:
        raise SystemExit(f"the nudged run failed: {child.stderr.strip()[-500:]}")
    nudged = {int(k): v for k, v in json.loads(child.stdout.strip().splitlines()[-1]).items()}
    plain = gaps(args.folder, names, args.selector, seeds, args.presolve, args.jobs)
    print(f"{args.selector}" + (f" --presolve {args.presolve:g}" if args.presolve else "") + ": gap closed, "
          "as it is and with the log targets one ulp up")
    print()
    print("| scenario | seed | as it is | one ulp up | difference |")
    print("|---|---|---|---|---|")
    for s in seeds:
        for name in names:
            a, b = plain[s][name], nudged[s][name]
            print(f"| {name} | {s} | {a:.3f} | {b:.3f} | {b - a:+.3f} |")
    diffs = [abs(nudged[s][n] - plain[s][n]) for s in seeds for n in names]
    print()
    print(f"mean |difference| {sum(diffs) / len(diffs):.3f}; largest {max(diffs):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
