"""The paper's study: experiment 1 then experiment 2, as named batches in the store.

A study named S keeps its profile set under the name S, its training batch as ``S:exp1`` and
one evaluation batch per selector as ``S:exp2:<selector>``. Every selector's run r plays the
same scenes (common random numbers), so differences are paired. :func:`study_summary` reads
only the store.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from delibctl import __version__
from delibctl.config import Config
from delibctl.coordination.selectors import SelectionRule
from delibctl.experiments.analysis import TrialRow, comparisons, experiment1_rms, summarise
from delibctl.experiments.batch import Batch
from delibctl.experiments.runs import TRAIN_STREAM, VALIDATION_STREAM, RunPlan, evaluate_stream

PROCESSES = ("binary", "qualitative", "quantitative")
QUICK = {"train_trials": 12, "block_trials": 6, "validation_trials": 4, "runs": 2, "trials": 5}

# The paper's figures, for side-by-side comparison (section V).
PAPER = {
    "coordinated_success_pct": 70.0,
    "coordinated_time_share_of_quantitative": 0.5,
    "rms_converges_to": "between 1 and 2",
    "physical_limit_share_of_failures": 0.20,
}


def exp1_name(study: str) -> str:
    return f"{study}:exp1"


def validation_name(study: str) -> str:
    return f"{study}:exp1-validation"


def exp2_name(study: str, selector: str) -> str:
    return f"{study}:exp2:{selector}"


def batches(study: str, cfg: Config) -> list[Batch]:
    e = cfg.experiment
    train = tuple(RunPlan("train", p, e.seed, TRAIN_STREAM, e.train_trials) for p in PROCESSES)
    out = [Batch(exp1_name(study), "train", cfg, train, study, True)]
    # Held-out trials of each process, every budget scored, never learnt from (Figure 10).
    held = tuple(RunPlan("train", p, e.seed, VALIDATION_STREAM, e.validation_trials) for p in PROCESSES)
    out.append(Batch(validation_name(study), "validate", cfg, held, None, False))
    rule = SelectionRule("tolerance", cfg.learning.tolerance)
    for selector in e.selectors:
        plans = tuple(RunPlan("evaluate", selector, e.seed, evaluate_stream(r), e.trials, None, False, rule) for r in range(e.runs))
        out.append(Batch(exp2_name(study, selector), "evaluate", cfg, plans, study if selector == "coordinated" else None, False))
    return out


def quick(cfg: Config) -> Config:
    return cfg.replace("experiment", **QUICK)


def study_summary(store: Any, study: str) -> dict[str, Any]:
    """Everything the report shows, computed from the store."""
    info = store.get_study(exp1_name(study))
    first = Batch.from_dict(info.name, info.config)
    cfg = first.cfg
    rms = experiment1_rms(
        [r[1:] for r in store.train_samples(validation_name(study))], store.snapshot_map(study)
    )
    rows: dict[str, list[TrialRow]] = {}
    for selector in cfg.experiment.selectors:
        if store.find_study(exp2_name(study, selector)) is not None:
            rows[selector] = [TrialRow(*r) for r in store.trial_rows(exp2_name(study, selector))]
    summary = summarise(rows)
    comps = comparisons(summary)
    out: dict[str, Any] = {
        "study": study,
        "version": __version__,
        "config": cfg.to_dict(),
        "experiment1": [dataclasses.asdict(b) for b in rms],
        "experiment2": {k: v.as_dict() for k, v in summary.items()},
        "comparisons": comps,
        "paper": PAPER,
    }
    out["claims"] = claims(summary, comps, rms)
    return out


def claims(summary: dict, comps: dict, rms: list) -> list[dict[str, Any]]:  # type: ignore[type-arg]
    """The paper's claims and whether this study's numbers support them."""
    out: list[dict[str, Any]] = []

    def add(claim: str, holds: bool | None, evidence: str, paper: str = "") -> None:
        out.append({"claim": claim, "holds": holds, "evidence": evidence, "paper": paper})

    c = comps
    if "quantitative" in c:
        q = c["quantitative"]
        add("coordinated is not significantly worse than always-quantitative in success",
            bool(q["success_diff_pct"] >= 0 or not q["success_p"] < 0.05),
            f"difference {q['success_diff_pct']:+.1f} points, paired t-test p = {q['success_p']:.3g}",
            "70% vs quantitative, difference not significant")
        add("coordinated uses at most 60% of always-quantitative's reasoning time (paper: about half)",
            bool(q["time_ratio"] <= 0.6), f"ratio {q['time_ratio']:.2f}, p = {q['time_p']:.3g}",
            "almost half (Figure 12)")
    for control in ("binary", "random"):
        if control in c:
            d = c[control]
            add(f"coordinated beats always-{control}" if control == "binary" else "coordinated beats random selection",
                bool(d["success_diff_pct"] > 0), f"difference {d['success_diff_pct']:+.1f} points, p = {d['success_p']:.3g}",
                "coordinated highest (Figure 11)")
    if "coordinated" in summary:
        s = summary["coordinated"].success.mean
        best = max(summary.items(), key=lambda kv: kv[1].success.mean if kv[0] not in ("perfect", "oracle") else -1)[0]
        add("coordinated has the highest success of the paper's selectors (paper: 70%)",
            best == "coordinated", f"coordinated {s:.1f}%, highest control-or-coordinated: {best}", "70%")
    by_process: dict[str, dict[int, tuple[float, int]]] = {}
    for b in rms:
        if math.isfinite(b.rms):
            acc = by_process.setdefault(b.process, {})
            s2, n = acc.get(b.block, (0.0, 0))
            acc[b.block] = (s2 + b.rms ** 2 * b.samples, n + b.samples)
    for proc, blocks in sorted(by_process.items()):
        if len(blocks) >= 2:
            first, last = min(blocks), max(blocks)
            r0 = math.sqrt(blocks[first][0] / blocks[first][1])
            r1 = math.sqrt(blocks[last][0] / blocks[last][1])
            add(f"experiment 1: the RMS of {proc}'s profiles falls from the first block to the last",
                r1 < r0, f"{r0:.3f} m -> {r1:.3f} m", "converges to between 1 and 2 (Figure 10)")
    return out
