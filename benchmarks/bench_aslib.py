"""The selection core on public ASlib scenarios: the table of issue 29, measured in one run.

    python benchmarks/bench_aslib.py ../shared/aslib                  # every scenario folder in it
    python benchmarks/bench_aslib.py DIR --selectors bins,regression,ensemble --jobs 2 --json out.json
    python benchmarks/bench_aslib.py DIR --only BNSL-2016 --selectors ensemble   # the speed row
    python benchmarks/bench_aslib.py DIR --selectors auto,auto:pick=1se          # a learner's settings

For every scenario it cross-validates each selector on the scenario's own cv.arff folds (feature
costs charged, as published selector figures are), and prints per selector the PAR10 (or the
scenario's measure) and the gap closed, beside the VBS, the SBS and the best published LLAMA model
(ASlib's LLAMA result pages for the seven scenarios of issue 29; "-" for any other scenario). The
last column compares delibctl's recommended learner, ``ensemble`` (the top learners of an inner
cross-validation inside each training fold voting, never chosen by the test folds), with it. Wall-clock and
CPU seconds (this process and its fold workers) per selector and scenario are printed beside it (whole 10-fold
evaluations on this host; not a test).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

# Best published LLAMA model per scenario: gap closed (ASlib's LLAMA result pages; the shared
# scenarios' README). Only used to print the comparison; nothing is tuned on it.
PUBLISHED = {
    "BNSL-2016": ("regr.lm", 0.866), "SAT11-HAND": ("classif.ksvm", 0.748),
    "CSP-Minizinc-Time-2016": ("classif.ksvm", 0.640), "MAXSAT19-UCMS": ("classif.ksvm", 0.332),
    "GLUHACK-2018": ("regr.randomForest", 0.444), "MIP-2016": ("classif.randomForest", 0.128),
    "CPMP-2015": ("classif.randomForest", 0.262),
}
DEFAULT_SELECTORS = "bins,sbs,regression,linear,classification,pairwise,svm,partition,auto,ensemble"
RECOMMENDED = "ensemble"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a folder of ASlib scenario folders (or one scenario)")
    parser.add_argument("--selectors", default=DEFAULT_SELECTORS)
    parser.add_argument("--only", default="", help="comma-separated scenario names")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repetitions", type=int, default=1)
    parser.add_argument("--json", type=Path, help="also write every figure here")
    parser.add_argument("--presolve", type=float, default=0.0, metavar="F",
                        help="a pre-solver ahead of every selector, budgets up to F x cutoff (aslib evaluate --presolve --presolve-budget F)")
    parser.add_argument("--presolve-pick", default="best", choices=("best", "1se"), help="aslib evaluate --presolve-pick")
    parser.add_argument("--no-feature-costs", action="store_true", help="charge no feature costs (for comparison only)")
    args = parser.parse_args()

    from delibctl.aslib.scenario import read_scenario
    from delibctl.aslib.select import evaluate
    from delibctl.registry import LEARNERS

    folders = [args.folder] if (args.folder / "description.txt").exists() else sorted(
        p for p in args.folder.iterdir() if (p / "description.txt").exists())
    only = {s for s in args.only.split(",") if s}
    names = [s for s in args.selectors.split(",") if s]
    rows: list[dict[str, object]] = []
    for folder in folders:
        if only and folder.name not in only:
            continue
        sc = read_scenario(folder)
        entry: dict[str, object] = {"scenario": folder.name, "selectors": {}}
        for name in names:
            start, cpu_start = time.perf_counter(), cpu_seconds()
            result = evaluate(sc, built(LEARNERS, name), repetitions=args.repetitions, seed=args.seed, jobs=args.jobs,
                              charge_costs=not args.no_feature_costs, presolve=args.presolve,
                              presolve_pick=args.presolve_pick)
            seconds, cpu = time.perf_counter() - start, cpu_seconds() - cpu_start
            entry.update({**result.facts(), "scenario": folder.name, "scenario_id": result.scenario})
            entry["selectors"][name] = {**result.scores(), "seconds": seconds, "cpu_seconds": cpu}  # type: ignore[index]
            print(f"{folder.name:24s} {name:15s} score {result.selector:10.1f}  gap {result.gap_closed:7.3f}  "
                  f"{seconds:6.1f} s wall {cpu:6.1f} s CPU" + (f"  chose {result.chosen}" if result.chosen else "")
                  + (f"  pre {result.presolvers} solved {result.solved_by_presolver:g}" if result.presolve else ""), file=sys.stderr, flush=True)
        rows.append(entry)
    print(table(rows, names))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float))
    return 0


def cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (``--jobs``' fold workers,
    joined at the end of every evaluation)."""
    own, done = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + done.ru_utime + done.ru_stime


def built(learners: object, name: str) -> object:
    """The learner a ``--selectors`` entry names: ``NAME`` or ``NAME:KEY=VALUE;KEY=VALUE``
    (``auto:pick=1se``), the settings read as ``aslib evaluate --param`` reads them."""
    base, _, settings = name.partition(":")
    cls = learners.load(base)  # type: ignore[attr-defined]
    return cls.from_params(dict(kv.split("=", 1) for kv in settings.split(";") if kv))


def table(rows: list[dict[str, object]], names: list[str]) -> str:
    """Markdown: per scenario VBS, SBS, each selector's gap closed (PAR10), LLAMA's best."""
    head = ["scenario", "VBS", "SBS"] + [f"{n}: gap (score)" for n in names] + ["best LLAMA: gap", f"{RECOMMENDED} ≥ LLAMA"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    gaps: dict[str, list[float]] = {n: [] for n in names}
    published: list[float] = []
    for r in rows:
        sel = r["selectors"]  # type: ignore[index]
        cells = [str(r["scenario"]), f"{r['vbs']:.3f}", f"{r['sbs']:.3f}"]
        for n in names:
            s = sel[n]  # type: ignore[index]
            gaps[n].append(float(s["gap_closed"]))
            cells.append(f"{s['gap_closed']:.3f} ({s['score']:.1f})")
        model, best = PUBLISHED.get(str(r["scenario"]), ("-", float("nan")))
        published.append(best)
        cells.append(f"{best:.3f} ({model})")
        ours = sel.get(RECOMMENDED) if isinstance(sel, dict) else None  # type: ignore[union-attr]
        cells.append("-" if ours is None or math.isnan(best) else ("yes" if ours["gap_closed"] >= best else "no"))
        lines.append("| " + " | ".join(cells) + " |")
    mean = ["**mean**", "", ""] + [f"**{sum(g) / len(g):.3f}**" if g else "" for g in gaps.values()]
    known = [p for p in published if not math.isnan(p)]
    mean += [f"**{sum(known) / len(known):.3f}**" if known else "", ""]
    lines.append("| " + " | ".join(mean) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
