"""The selection core on public ASlib scenarios: the table of issue 29, measured in one run.

    python benchmarks/bench_aslib.py ../shared/aslib                  # every scenario folder in it
    python benchmarks/bench_aslib.py DIR --selectors bins,regression,ensemble --jobs 2 --json out.json
    python benchmarks/bench_aslib.py DIR --only BNSL-2016 --selectors ensemble   # the speed row
    python benchmarks/bench_aslib.py DIR --selectors auto,auto:pick=1se          # a learner's settings
    python benchmarks/bench_aslib.py DIR --selectors ensemble --presolve 0.1 --seeds 1-5   # five whole runs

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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
    from delibctl.selection.presolve import DEFAULT_ENTRIES, DEFAULT_PICK, ENTRIES, PICKS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a folder of ASlib scenario folders (or one scenario)")
    parser.add_argument("--selectors", default=DEFAULT_SELECTORS)
    parser.add_argument("--only", default="", help="comma-separated scenario names")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--seeds", default="", metavar="LIST",
                        help="whole runs at several seeds (1,2,3 or 1-5): the table's cells are the means over them, "
                             "and the recommended learner's gap is tested against LLAMA's mean + 0.05 (one-sided, over the seeds)")
    parser.add_argument("--repetitions", type=int, default=1)
    parser.add_argument("--json", type=Path, help="also write every figure here")
    parser.add_argument("--presolve", type=float, default=0.0, metavar="F",
                        help="a pre-solver ahead of every selector, budgets up to F x cutoff (aslib evaluate --presolve --presolve-budget F)")
    parser.add_argument("--presolve-pick", default=DEFAULT_PICK, choices=PICKS, help="aslib evaluate --presolve-pick")
    parser.add_argument("--presolvers", type=int, default=DEFAULT_ENTRIES, choices=ENTRIES, help="aslib evaluate --presolvers")
    parser.add_argument("--no-feature-costs", action="store_true", help="charge no feature costs (for comparison only)")
    args = parser.parse_args()

    from delibctl.aslib.scenario import read_scenario
    from delibctl.aslib.select import evaluate
    from delibctl.registry import LEARNERS

    folders = [args.folder] if (args.folder / "description.txt").exists() else sorted(
        p for p in args.folder.iterdir() if (p / "description.txt").exists())
    only = {s for s in args.only.split(",") if s}
    names = [s for s in args.selectors.split(",") if s]
    seeds = parse_seeds(args.seeds) if args.seeds else [args.seed]
    env = environment()  # once: the libraries and the processor do not change within a run
    print(f"environment: {env}", file=sys.stderr, flush=True)
    # A folder of scenarios this project has not seen may hold one it cannot read, or one a
    # selector or an option cannot score (--presolve on a quality measure): that scenario, or
    # that cell, is named with the reason and the rest of the table is still measured.
    scenarios, skipped = [], []
    for folder in folders:
        if only and folder.name not in only:
            continue
        try:
            scenarios.append((folder, read_scenario(folder)))
        except ValueError as exc:
            skipped.append({"scenario": folder.name, "skipped": str(exc)})
            print(f"{folder.name:24s} skipped: {exc}", file=sys.stderr, flush=True)
    runs: dict[int, list[dict[str, object]]] = {}
    for seed in seeds:
        rows: list[dict[str, object]] = []
        for folder, sc in scenarios:
            entry: dict[str, object] = {"scenario": folder.name, "selectors": {}}
            for name in names:
                start, cpu_start = time.perf_counter(), cpu_seconds()
                try:
                    result = evaluate(sc, built(LEARNERS, name), repetitions=args.repetitions, seed=seed,
                                      jobs=args.jobs, charge_costs=not args.no_feature_costs, presolve=args.presolve,
                                      presolve_pick=args.presolve_pick, presolve_entries=args.presolvers)
                except ValueError as exc:
                    entry["selectors"][name] = {"error": str(exc)}  # type: ignore[index]
                    print(f"{folder.name:24s} {name:15s} seed {seed:<3d} error: {exc}", file=sys.stderr, flush=True)
                    continue
                seconds, cpu = time.perf_counter() - start, cpu_seconds() - cpu_start
                entry.update({**result.facts(), "scenario": folder.name, "scenario_id": result.scenario,
                              "environment": env})
                entry["selectors"][name] = {**result.scores(), "seconds": seconds, "cpu_seconds": cpu}  # type: ignore[index]
                print(f"{folder.name:24s} {name:15s} seed {seed:<3d} score {result.selector:10.1f}  "
                      f"gap {number(result.gap_closed, 7)}  {seconds:6.1f} s wall {cpu:6.1f} s CPU"
                      + (f"  chose {result.chosen}" if result.chosen else "")
                      + (f"  pre {result.presolvers} solved {result.solved_by_presolver:g}" if result.presolve else ""),
                      file=sys.stderr, flush=True)
            if "vbs" not in entry:  # no selector scored it: nothing of it to tabulate
                skipped.append({"scenario": folder.name, "skipped": "no selector scored it",
                                "selectors": entry["selectors"]})
                continue
            rows.append(entry)
        runs[seed] = rows
    if len(seeds) == 1:
        print(table(runs[seeds[0]], names))
    else:
        print(table(mean_over_seeds(runs, names), names, f" (mean of {len(seeds)} seeds)"))
        for name in names:
            print()
            print(seeds_table(runs, name))
    for row in skipped:
        print(f"\n{row['scenario']}: not in the table: {row['skipped']}")
    if args.json:
        out: object = runs[seeds[0]] if len(seeds) == 1 else [{"seed": k, "scenarios": v} for k, v in runs.items()]
        if skipped:  # a list of rows stays a list (what earlier runs' files hold) unless some were skipped
            out = {"runs": out, "skipped": skipped}
        args.json.write_text(json.dumps(out, indent=2, default=float))
    return 0


def number(value: object, width: int = 0, digits: int = 3) -> str:
    """A figure, or "-" where there is none: a gap is undefined when the SBS is the VBS, and a
    cell is missing where its selector could not score the scenario."""
    return f"{value:{width}.{digits}f}" if isinstance(value, (int, float)) and not math.isnan(value) else f"{'-':>{width}}"


def gap_of(cell: object) -> float | None:
    value = cell.get("gap_closed") if isinstance(cell, dict) else None
    return float(value) if isinstance(value, (int, float)) else None


def mean_of(values: Sequence[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def parse_seeds(text: str) -> list[int]:
    """``1,2,3`` or ``1-5`` (or both: ``1-3,7``), in order, each once."""
    seeds: list[int] = []
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            chunk = list(range(int(low), int(high) + 1)) if dash else [int(low)]
        except ValueError:
            raise SystemExit(f"--seeds: {part!r} is not a seed or a range A-B") from None
        seeds += [s for s in chunk if s not in seeds]
    if not seeds:
        raise SystemExit("--seeds: no seed given")
    return seeds


def mean_over_seeds(runs: dict[int, list[dict[str, object]]], names: list[str]) -> list[dict[str, object]]:
    """One row per scenario as one seed's, each selector's gap and score the mean over the seeds."""
    first = next(iter(runs.values()))
    rows = []
    for k, row in enumerate(first):
        merged = dict(row)
        merged["selectors"] = {}
        for n in names:
            cells = [runs[s][k]["selectors"][n] for s in runs]  # type: ignore[index]
            merged["selectors"][n] = {  # type: ignore[index]
                f: mean_of([float(c[f]) if isinstance(c.get(f), (int, float)) else None for c in cells])  # type: ignore[union-attr]
                for f in ("gap_closed", "score")}
        rows.append(merged)
    return rows


def seeds_table(runs: dict[int, list[dict[str, object]]], name: str) -> str:
    """A selector's gap per scenario and seed, how many seeds reach LLAMA's best, each seed's mean,
    and the one-sided test of the issue's target: the mean over the seven above LLAMA's + 0.05."""
    from delibctl.experiments.analysis import mean_interval, one_sided_paired_test

    seeds = list(runs)
    scenarios = [str(r["scenario"]) for r in next(iter(runs.values()))]
    gap = {(s, k): gap_of(runs[s][k]["selectors"].get(name))  # type: ignore[attr-defined]
           for s in seeds for k in range(len(scenarios))}
    head = ["scenario", *(f"seed {s}" for s in seeds), "mean", "best LLAMA", "seeds at or above"]
    lines = [f"{name} per seed", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k, sc in enumerate(scenarios):
        best = PUBLISHED.get(sc, ("-", float("nan")))[1]
        vals = [gap[(s, k)] for s in seeds]
        reach = "-" if math.isnan(best) else f"{sum(v is not None and v >= best for v in vals)} of {len(vals)}"
        lines.append("| " + " | ".join([sc, *(number(v) for v in vals), number(mean_of(vals)), number(best), reach])
                     + " |")
    seed_means = [mean_of([gap[(s, k)] for k in range(len(scenarios))]) for s in seeds]
    means = [m for m in seed_means if m is not None]
    reached = [sum((g := gap[(s, k)]) is not None and g >= PUBLISHED.get(sc, ("-", math.inf))[1]
                   for k, sc in enumerate(scenarios)) for s in seeds]
    lines.append("| " + " | ".join(["**mean**", *(number(m, digits=4) for m in seed_means),
                                    f"**{number(mean_of(means), digits=4)}**", "", ""]) + " |")
    lines.append("| " + " | ".join(["at or above LLAMA", *(f"{r} of {len(scenarios)}" for r in reached), "", "", ""]) + " |")
    known = [PUBLISHED[sc][1] for sc in scenarios if sc in PUBLISHED]
    if len(known) == len(scenarios) and len(means) == len(seeds) and all(v is not None for v in gap.values()):
        target = sum(known) / len(known) + 0.05
        ci = mean_interval(means)
        p = one_sided_paired_test(means, [target] * len(means), "greater")
        lines += ["", (f"mean over the seeds {ci.mean:.4f} (95% t interval {ci.low:.4f} to {ci.high:.4f}); "
                      f"one-sided t-test that it exceeds LLAMA's mean + 0.05 = {target:.4f}: p = {p:.3f}")]
    return "\n".join(lines)


def environment() -> str:
    """The libraries a learner's choices depend on, with their versions, and the processor they
    ran on: the same code, seed and versions gave BNSL-2016 0.836 on one machine and 0.863 on
    another (docs/aslib.md, seventh round), so a table is only reproducible beside both."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    found = []
    for name in ("delibctl", "numpy", "scipy", "scikit-learn"):
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            found.append(f"{name} -")
    return f"Python {platform.python_version()}, " + ", ".join(found) + f"; {processor()}"


def processor() -> str:
    """The CPU's model name and the instruction sets numpy's kernels use on it (its float64
    log and exp have AVX-512 kernels of their own, and call the C library's without), and
    OpenBLAS's kernel: where the same code and versions can round differently."""
    model = platform_model()
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # type: ignore[import-not-found]
        simd = [f for f in ("AVX512F", "AVX512_SKX", "AVX2", "FMA3") if __cpu_features__.get(f)]
        levels = [d for d in __cpu_dispatch__ if __cpu_features__.get(d)]
        simd_text = f"numpy SIMD {'+'.join(simd) or 'baseline'} (dispatch {', '.join(levels) or 'none'})"
    except ImportError:  # numpy's private module moved: say so rather than guess
        simd_text = "numpy SIMD unknown"
    blas = ""
    try:
        import threadpoolctl  # type: ignore[import-untyped]

        blas = ", ".join(f"{i['internal_api']} {i.get('architecture') or ''}".strip()
                         for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas")
    except ImportError:
        pass
    return f"{model}, {simd_text}" + (f", {blas}" if blas else "")


def platform_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo; platform.processor() elsewhere)."""
    import platform

    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (``--jobs``' fold workers,
    joined at the end of every evaluation)."""
    own, done = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + done.ru_utime + done.ru_stime


def built(learners: Any, name: str) -> Any:  # a registry, a Learner (benchmarks import no types)
    """The learner a ``--selectors`` entry names: ``NAME`` or ``NAME:KEY=VALUE;KEY=VALUE``
    (``auto:pick=1se``), the settings read as ``aslib evaluate --param`` reads them."""
    base, _, settings = name.partition(":")
    cls = learners.load(base)
    return cls.from_params(dict(kv.split("=", 1) for kv in settings.split(";") if kv))


def table(rows: list[dict[str, object]], names: list[str], over: str = "") -> str:
    """Markdown: per scenario VBS, SBS, each selector's gap closed (PAR10), LLAMA's best."""
    head = (["scenario", "VBS", "SBS"] + [f"{n}: gap (score){over}" for n in names]
            + ["best LLAMA: gap", f"{RECOMMENDED} ≥ LLAMA"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    gaps: dict[str, list[float]] = {n: [] for n in names}
    published: list[float] = []
    for r in rows:
        sel = r["selectors"]  # type: ignore[index]
        cells = [str(r["scenario"]), f"{r['vbs']:.3f}", f"{r['sbs']:.3f}"]
        for n in names:
            s = sel[n]  # type: ignore[index]
            if "error" in s:
                cells.append("error (stderr and --json say why)")
                continue
            gap = gap_of(s)
            if gap is not None:  # undefined where the SBS is the VBS: left out of the mean
                gaps[n].append(gap)
            cells.append(f"{number(gap)} ({number(s['score'], digits=1)})")
        model, best = PUBLISHED.get(str(r["scenario"]), ("-", float("nan")))
        published.append(best)
        cells.append("-" if math.isnan(best) else f"{best:.3f} ({model})")
        ours = gap_of(sel.get(RECOMMENDED)) if isinstance(sel, dict) else None  # type: ignore[union-attr]
        cells.append("-" if ours is None or math.isnan(best) else ("yes" if ours >= best else "no"))
        lines.append("| " + " | ".join(cells) + " |")
    mean = ["**mean**", "", ""] + [f"**{sum(g) / len(g):.3f}**" if g else "" for g in gaps.values()]
    known = [p for p in published if not math.isnan(p)]
    mean += [f"**{sum(known) / len(known):.3f}**" if known else "", ""]
    lines.append("| " + " | ".join(mean) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
