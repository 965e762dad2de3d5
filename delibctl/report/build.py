"""The report folder: the paper's Figures 10-12 with this study's numbers, figures beyond the
paper, report.md and report.html (figures embedded). Reads the store, never a cache.
"""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.report.figures import (
    DECOMPOSITION_FIGURE,
    DPI,
    FIGSIZE,
    FIGURES,
    arm_label,
    draw_figure,
    figure_png,
    selector_order,
)
from delibctl.report.markdown import config_md, figures_md, md_table
from delibctl.report.page import markdown_html

if TYPE_CHECKING:
    from delibctl.config import WorldConfig
    from delibctl.perception.layout import ClassLayout
    from delibctl.store.interface import ExperienceStore
    from delibctl.trial import TrialResult

# What drawing the figures imports (the report command loads them before it reads the store).
FIGURE_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.patches", "scipy.stats")

# The figures are drawn in figures.py; their names, size and drawing are still read from here.
__all__ = ["DPI", "FIGSIZE", "FIGURES", "FIGURE_MODULES", "build_report", "claim_cells", "draw_figure",
           "experiment2_rows"]


def build_report(store: ExperienceStore, study: str, out: Path, workers: int | None = None,
                 executor: str = "local", scheduler: str | None = None) -> dict[str, Any]:
    """Write the report folder of a study or a group of replicates; ``workers`` processes draw
    the figures (default: the cores), on ``executor`` (make_executor's). A group's figures show
    its replicates pooled."""
    from delibctl.experiments.executor import Pending, default_workers, make_executor
    from delibctl.experiments.study import exp2_name, find_group
    from delibctl.experiments.summary import study_summary

    out.mkdir(parents=True, exist_ok=True)
    group = find_group(store, study)
    members = [study] if group is None else [m for m, _ in group.members if store.find_study(exp2_name(m, "coordinated"))]
    # Six independent figures of ~0.1 s each are most of a report's time, so they are drawn
    # in worker processes: the two that need no summary are handed out while this process
    # computes it, then the rest, slowest first so that the workers finish together. (Warming
    # the workers up while the store was read was tried: on two cores it only slowed the reads.)
    n = min(len(FIGURES), default_workers() if workers is None else workers)
    if workers is None and executor == "local" and "fork" not in multiprocessing.get_all_start_methods():
        n = 1  # a spawned worker imports matplotlib afresh (~1 s): more than it would save
    # A dask worker may be on another machine: it returns the PNG, which this process writes.
    remote = executor != "local"
    with make_executor(n, executor, scheduler) as pool:

        def draw(figure: tuple[str, Any]) -> Pending[Any]:
            return pool.submit(figure_png, None, figure) if remote else pool.submit(draw_figure, out, figure)

        choices = pooled_choices(store, [exp2_name(m, "coordinated") for m in members])
        example = members[0] if members else group.members[0].study  # type: ignore[union-attr]
        tasks = [draw(("choices_heatmap.png", choices)), draw(("example_trial.png", _example_trial(store, example)))]
        summary = study_summary(store, study)
        extra = [DECOMPOSITION_FIGURE[0]] if summary.get("decomposition") else []  # only with its section
        tasks += [draw((name, summary)) for name in
                  ("tradeoff.png", "figure10_rms.png", "figure11_success.png", "figure12_reasoning_time.png", *extra)]
        drawn = {_written(out, task.result()) for task in tasks}
    assert drawn == {*FIGURES, *extra}, drawn
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True, default=str), encoding="utf-8")
    md = _markdown(summary)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(markdown_html(md, out, f"delibctl study {summary['study']}"), encoding="utf-8")
    return summary


def _written(out: Path, drawn: str | tuple[str, bytes]) -> str:
    """A figure task's name; a PNG it returned (from a dask worker) is written into ``out`` first."""
    if isinstance(drawn, str):
        return drawn
    name, png = drawn
    (out / name).write_bytes(png)
    return name


def pooled_choices(store: ExperienceStore, batches: list[str]) -> tuple[list[tuple[int, str, float, int]], ClassLayout]:
    """How often each (class, process, budget) acted, summed over the batches that exist, and
    the class layout they were classified under (the first batch's; a study's share one)."""
    from delibctl.experiments.batch import Batch
    from delibctl.perception import PAPER_LAYOUT
    from delibctl.perception.layout import layout_of

    total: dict[tuple[int, str, float], int] = {}
    layout = None
    for name in batches:
        info = store.find_study(name)
        if info is not None:
            if layout is None:
                try:
                    cfg = Batch.from_dict(name, info.config).cfg
                    layout = layout_of(cfg.perception, cfg.world)
                except ValueError:  # not a batch this version reads: the paper's layout names it
                    pass
            for c, d, t, k in store.choice_counts(name):
                total[(c, d, t)] = total.get((c, d, t), 0) + k
    return [(c, d, t, k) for (c, d, t), k in sorted(total.items())], layout or PAPER_LAYOUT


def _example_trial(store: ExperienceStore, study: str) -> tuple[WorldConfig, TrialResult, str]:
    """Replay the first stored coordinated trial from its seed and the stored profiles; the
    title names it as the store does (its run, as `delibctl runs show` takes it, and index)."""
    from delibctl.deliberation import build_processes
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.runs import make_selector
    from delibctl.experiments.study import exp1_name, exp2_name
    from delibctl.trial import run_trial

    name = exp2_name(study, "coordinated")
    if store.find_study(name) is None:
        name = exp1_name(study)
    info = store.get_study(name)
    batch = Batch.from_dict(info.name, info.config)
    plan = batch.plans[0]
    digest = info.config.get("knowledge_digest")
    stored = store.load_knowledge(batch.cfg.knowledge.seed, digest=digest) if digest else None
    processes = build_processes(batch.cfg, stored)  # None: acquire it again (older batches)
    profiles = store.load_profiles(study)
    selector = make_selector(plan, batch.cfg, processes, profiles)
    result = run_trial(batch.cfg, plan.seed_of(0), selector, processes, record_trajectory=True)
    return batch.cfg.world, result, f"{batch.run_name(0)} · trial 0"


# The experiment-2 table and the claims table, as the report and `reproduce` show them.
EXPERIMENT2_COLUMNS = ("selector", "interceptions % (95% CI)", "goal-bound intercepted % (95% CI)",
                       "reasoning ms / 100 trials (95% CI)", "goals per 100 trials (total)",
                       "failures out of reach")
CLAIM_COLUMNS = ("claim", "paper", "verdict", "estimate", "p", "evidence")


def _interval(iv: dict[str, float], fmt: str = ".1f") -> str:
    return f"{iv['mean']:{fmt}} ({iv['low']:{fmt}}-{iv['high']:{fmt}})"


def goal_bound_count(part: dict[str, Any]) -> int | None:
    """The goal-bound trials every selector of ``part`` played (the same scenes: one number),
    None when they differ or are not recorded (each row then says its own)."""
    counts = {s["goal_bound_trials"] for s in part["experiment2"].values()}
    return counts.pop() if len(counts) == 1 and None not in counts else None


def experiment2_caption(counts: dict[str, int | None]) -> str:
    """What EXPERIMENT2_COLUMNS' counts mean; ``counts``: each table's (or subject's) goal-bound
    trials (goal_bound_count), by name ("" for a single table)."""
    known = {name: n for name, n in counts.items() if n is not None}
    if len(set(known.values())) == 1:  # the same scenes' count: said once
        known = {"": next(iter(known.values()))}
    shown = [f"{n:,}" + (f" ({name})" if name else "") for name, n in known.items()]
    of = f"of the {' / '.join(shown)} trials" if shown else "of N: of the trials"
    return (f"goal-bound: {of} whose ball would have entered the goal with no goalie; goals: per 100 trials "
            "(the total in brackets); failures out of reach: the share of the selector's N failures that no "
            "goalie motion could have touched")


def part_caption(part: dict[str, Any]) -> str:
    """experiment2_caption of one table's part (a study, a replicate, an evaluate batch)."""
    return experiment2_caption({"": goal_bound_count(part)})


def experiment2_rows(part: dict[str, Any]) -> list[tuple[str, ...]]:
    """One row of EXPERIMENT2_COLUMNS per selector of a summary (or of one replicate's part),
    and the reachability ceiling's row after perfect's (else last)."""
    rows: list[tuple[str, ...]] = []
    vb = part.get("virtual_best")
    arms = list((vb or {}).get("arm_budgets", {}))
    shared = goal_bound_count(part)  # said once, in the caption
    # The selectors first, then the fixed arms in order of cost (with the yardsticks they make).
    order = selector_order(part)
    for name in order:
        s = part["experiment2"][name]
        gb = s["goal_bound_interceptions_pct"]
        if s["goal_bound_trials"] is None:
            gb_text = "not recorded"
        elif gb is None:
            gb_text = "no goal-bound trials"
        else:
            gb_text = _interval(gb) + ("" if shared is not None else f" of {s['goal_bound_trials']}")
        share = s["out_of_reach_share_of_failures"]
        if s["failures"] == 0:
            share_text = "no failures"
        elif share is None:
            share_text = "not recorded"
        else:
            share_text = f"{100 * share:.0f}% of {s['failures']}"
        rows.append((arm_label(name, part), _interval(s["interceptions_pct"]), gb_text,
                     _interval(s["reasoning_ms_per_100"], ",.0f"),
                     f"{s['goals_per_100']['mean']:.1f} ({s['goals_conceded']})", share_text))
    ceiling = part.get("ceiling")
    row = ("reachability ceiling (upper bound: trials not proven out of reach)",
           "not recorded" if ceiling is None else _interval(ceiling["reachable_pct"]), "", "", "", "")
    names = [r[0] for r in rows]
    rows.insert(names.index("perfect") + 1 if "perfect" in names else len(order) - len(arms), row)
    if vb is not None:
        rows += [(f"single best fixed arm (SBS, hindsight): {arm_label(vb['sbs'], part)}", _interval(vb["sbs_pct"]),
                  "", "", "", ""),
                 (f"virtual best of the {len(vb['arms'])} fixed arms (VBS: per trial, hindsight)",
                  _interval(vb["vbs_pct"]), "", "", "", "")]
        closed = vb.get("coordinated_gap_closed")
        if closed is not None:
            rows.append(("coordinated: share of the SBS -> VBS gap closed", f"{closed:.3f}", "", "", "", ""))
    return rows


def claim_cells(claim: dict[str, Any]) -> tuple[str, ...]:
    """A claim as CLAIM_COLUMNS' cells."""
    e, unit = claim.get("estimate"), claim.get("unit", "")
    if e is None:
        estimate = "-"
    elif unit == "points":
        estimate = f"{e:+.1f} points"
    elif unit == "ratio":
        estimate = f"{e:.2f}x"
    else:
        estimate = f"{e:+.3f} {unit}"
    return (claim["claim"], claim.get("paper", ""), claim["verdict"], estimate, _p_text(claim.get("p")),
            claim["evidence"])


# Where perfect prediction's lead comes from (`delibctl decompose`), as the report and the command show it.
DECOMPOSITION_COLUMNS = ("step", "interceptions % (95% CI)", "vs the step before: points (95% CI)", "p")


def _points(iv: dict[str, float]) -> str:
    return f"{iv['mean']:+.1f} ({iv['low']:+.1f} to {iv['high']:+.1f})"


def _p_text(p: float | None) -> str:
    return "-" if p is None else "< 0.001" if p < 0.001 else f"{p:.3g}"


def decomposition_rows(table: dict[str, Any]) -> list[tuple[str, ...]]:
    """One row of DECOMPOSITION_COLUMNS per step, then the total (perfect minus quantitative)."""
    rows: list[tuple[str, ...]] = []
    for i, step in enumerate(table["steps"]):
        inc = step["increment"]
        change = f" ({step['change']})" if step["change"] else ""
        text = "" if inc is None else (f"{inc['label']}: " if inc["label"] != step["label"] else "") + _points(inc["points"])
        rows.append((f"{i}. {step['label']}{change}", _interval(step["interceptions_pct"]), text,
                     "" if inc is None else _p_text(inc["p"])))
    total = table["total"]
    rows.append(("perfect minus quantitative (the sum of the steps)", "", _points(total["points"]), _p_text(total["p"])))
    return rows


def _decomposition_section(table: dict[str, Any], group: bool) -> list[str]:
    """"Where perfect prediction's lead comes from": the table of `delibctl decompose` and its figure."""
    runs = table["runs"]
    lines = ["## Where perfect prediction's lead comes from", "",
             "Always-quantitative at its largest budget (the paper's control) and perfect prediction differ in three ways at "
             "once: perfect's plan takes effect with no delay, it knows exactly what a collision does, and it sees "
             "the ball's path through every collision. `delibctl decompose` adds them to always-quantitative one "
             "at a time, on this study's own experiment-2 scenes (the same trial seeds run for run): a "
             "deliberation charged 0 ms (`processes.time_model = \"free\"`; the budget still fixes the chain's "
             "depth), the exact law of a static frictionless obstacle instead of the matched element's stored "
             "outcome (`processes.case_adaptation = \"exact\"`), and chains of up to 5 collisions "
             "(`processes.max_chain = 5`) at the largest budget. These are references that say how much each "
             "difference is worth, not a robot anyone would build. \"The rest\" is what perfect's true path "
             "knows beyond that chain (collisions past the fifth and motion past `processes.horizon` among it).",
             "",
             f"Each increment is the paired difference from the row before over the {runs} run"
             f"{'s' if runs != 1 else ''} every step played" + (" (all replicates' pooled)" if group else "")
             + ", with its Student-t 95% interval and two-sided paired t-test; every row is taken over those runs, "
             "so the increments add up to perfect minus quantitative (a --runs smaller than the study's makes the "
             "quantitative and perfect rows differ from the experiment-2 table's).", ""]
    lines += md_table(DECOMPOSITION_COLUMNS, decomposition_rows(table))
    name, caption = DECOMPOSITION_FIGURE
    return lines + ["", f"![{caption}]({name})", ""]


def _intro(summary: dict[str, Any], group: bool) -> list[str]:
    """The title, what the study is (a group: its replicates) and any warning about it."""
    lines = [f"# delibctl study `{summary['study']}`", "",
             f"delibctl {summary['version']}. This project's numbers, read from its experience store, beside the "
             "paper's (Ulam, section V).", ""]
    if group:
        members = ", ".join(f"`{m['study']}` (seed {m['seed']})" for m in summary["group"]["members"])
        lines += [f"A group of {len(summary['group']['members'])} replicate studies, each trained and evaluated "
                  f"from its own seed derived from the group's: {members}. Each replicate's table comes first; "
                  "the pooled table and the claims use every paired run of every replicate.", ""]
        if summary["group"]["missing"]:
            lines += [f"Not run yet (finish with `delibctl reproduce --resume`): "
                      f"{', '.join(summary['group']['missing'])}.", ""]
    if summary.get("legacy"):
        lines += ["**Warning:** this study was recorded by a delibctl from before its science changed (issue 10: "
                  "exact-law knowledge, the cycle-end measure, no confirmation window, no ceiling); its config is "
                  "shown with today's defaults for the settings it did not have.", ""]
    if summary.get("tuning_seeds_used"):
        lines += [f"**Warning:** seed {', '.join(map(str, summary['tuning_seeds_used']))} is one of the config's tuning "
                  "seeds, on which its constants were chosen: the claims below are not tested on held-out seeds.", ""]
    return lines


def _experiment2_section(summary: dict[str, Any], group: bool) -> list[str]:
    """Experiment 2: each replicate's table, then the (pooled) study's."""
    lines = ["## Experiment 2 (Figures 11 and 12)", "",
             "Interceptions are the paper's measure (the ball touched the goalie and no goal followed). "
             "Goal-bound interceptions count only the trials whose ball would have entered the goal with no "
             "goalie (per run, over the runs that had any). Failures out of reach: the share of the trials "
             "not intercepted that the reachability ceiling proves no admissible goalie motion could have "
             "touched. The reachability ceiling row is an upper bound: the share of trials not proven out "
             "of reach (no admissible goalie motion could have touched the others; a trial it counts is not "
             "proven touchable, let alone interceptable), a property of the scenes, which every selector "
             "shares. Intervals are Student-t 95% intervals over runs, clipped to what can happen (0-100%, "
             "time >= 0). \"not recorded\": the stored trials do not carry that fact (stored before schema "
             "revision 0004, or by a trial loop that did not compute it).",
             ""]
    for k, part in enumerate(summary.get("replicates", ()), 1):
        lines += [f"### Replicate {k}: `{part['study']}` (seed {part['seed']})", ""]
        lines += md_table(EXPERIMENT2_COLUMNS, experiment2_rows(part)) + [""]
    if group:
        lines += ["### All replicates pooled", ""]
    lines += md_table(EXPERIMENT2_COLUMNS, experiment2_rows(summary))
    return lines + ["", experiment2_caption(experiment2_counts(summary)) + "."]


def experiment2_counts(summary: dict[str, Any]) -> dict[str, int | None]:
    """Each experiment-2 table's goal-bound trials (experiment2_caption): a study's, or each
    replicate's and the pooled ones."""
    parts = {p["study"]: goal_bound_count(p) for p in summary.get("replicates", ())}
    return {**parts, ("pooled" if parts else ""): goal_bound_count(summary)}


def _claims_section(summary: dict[str, Any], group: bool) -> list[str]:
    """The paper's claims as tested here (a group: also on each replicate alone), and the paper's numbers."""
    from delibctl.experiments.analysis import MIN_RUNS

    lines = ["", "## The paper's claims", "",
             "Each claim is a one-sided paired t-test over the runs (all replicates' runs pooled, for a group) at "
             f"5%, and only on {MIN_RUNS} paired runs or more: fewer say \"too few runs (n)\", untested (too "
             "little power to mean anything). *Beats*: holds if significant; otherwise \"higher, not "
             "significant\" when the estimate points the claimed way, else \"fails\". *Not worse*: fails if "
             "significantly worse; else holds when the estimate is on the claimed side, and is \"not rejected "
             "(n runs)\" when it falls short: no evidence against is not evidence for. Estimates are "
             "differences in points or ratios of means.", ""]
    lines += md_table(CLAIM_COLUMNS, [claim_cells(c) for c in summary["claims"]])
    if group:
        for k, part in enumerate(summary["replicates"], 1):
            lines += ["", f"### Claims on replicate {k} alone (`{part['study']}`)", ""]
            lines += md_table(CLAIM_COLUMNS, [claim_cells(c) for c in part["claims"]])
    lines += ["", "Paper: coordinated 70% interceptions, not significantly better than always-quantitative, with "
              "about half its reasoning time; RMS converging to between one and two; ~20% of failures "
              "put down to the robot's physical limits (here: the failures out of reach).", ""]
    return lines


def _experiment1_section(summary: dict[str, Any], group: bool) -> list[str]:
    """Experiment 1: the RMS of each arm's profile at each checkpoint."""
    lines = ["## Experiment 1 (Figure 10)", "",
             "After 1, 3 and 10 training trials (`experiment.early_checkpoints`) and then every block of "
             "training trials, the profile snapshot Q(C, d, t) is scored against the "
             "errors of held-out validation trials of the same process (every budget scored, never learnt "
             "from): RMS of (Q - e) over those samples. The floor is the RMS of the same errors about "
             "their class means, which no per-class estimate can beat; errors are in metres (the paper's "
             "unit is not stated)." + (" A group's figure pools every replicate's validation samples." if group else ""),
             ""]
    columns = (("study",) if group else ()) + ("process", "budget ms", "trials", "RMS (m)", "floor (m)", "samples")
    lines += md_table(columns, [
        ((b["study"],) if group else ()) + (b["process"], f"{b['budget_ms']:g}", str(b["trials_done"]),
                                            f"{b['rms']:.4f}", f"{b['floor']:.4f}", str(b["samples"]))
        for b in summary["experiment1"]])
    return lines


def _differences_section(c: dict[str, Any]) -> list[str]:
    """Why these numbers differ from the paper's, in the terms of the config ``c``."""
    lines = ["", "## Why these numbers differ from the paper's", "",
             "- Some kicks cannot be reached at all (the reachability ceiling row), and the predictors' "
             "knowledge is approximate (each collision is predicted from the nearest stored element's outcome, "
             "as in the paper's Figure 7), so even the most accurate process misses what perfect prediction "
             "catches.",
             (f"- Predictions are scored on the mean error over the next {c['evaluation']['horizon_s']:g} s "
              "(`evaluation.measure = \"horizon\"`), the stretch the interception plan is made from, not only "
              "at the 200 ms cycle's end: at the cycle's end most arms predict the same straight leg, and "
              "profiles learnt on it cannot tell a good plan from a bad one."
              if c["evaluation"]["measure"] == "horizon" else
              "- Predictions are scored at the 200 ms cycle's end (`evaluation.measure = \"cycle\"`), the "
              "paper's literal measure."),
             f"- The impending-collision features look {c['perception']['lookahead']:g} s ahead and the coordinator "
             f"takes the cheapest arm within {c['learning']['tolerance']:g} m of the best. The defaults of both "
             f"were chosen on the tuning seeds {', '.join(map(str, c.get('tuning', {}).get('seeds', [])))} "
             "(docs/decisions.md has the table); a config or option that changes them says so itself.",
             "- The oracle is the virtual best on the evaluation measure (least error in hindsight, on the measure "
             "the coordinator optimises), not on interceptions. `perfect` is perfect prediction with our planner, "
             "not a ceiling either: the reachability ceiling is the only one.", ""]
    return lines


def _robustness_section(robust: dict[str, Any]) -> list[str]:
    """Which claims hold under other choices (`delibctl robustness`)."""
    lines = ["## Robustness: which claims hold under other choices", "",
             "Each column changes one setting and re-runs the study (`delibctl robustness`), with the same "
             "study seed, so its replicates play the same scenes; its claims are tested the same way. "
             "Columns with fewer runs than this study have less power: a \"not significant\" there is weaker "
             "evidence.", ""]
    lines += md_table(("claim", *robust["columns"]), [(r["claim"], *r["verdicts"]) for r in robust["rows"]])
    lines += [""]
    return lines


def _markdown(summary: dict[str, Any]) -> str:
    group = "replicates" in summary
    lines = _intro(summary, group)
    lines += _experiment2_section(summary, group)
    lines += _claims_section(summary, group)
    lines += _experiment1_section(summary, group)
    lines += _differences_section(summary["config"])
    if summary.get("robustness"):
        lines += _robustness_section(summary["robustness"])
    if summary.get("decomposition"):
        lines += _decomposition_section(summary["decomposition"], group)
    lines += figures_md(FIGURES) + config_md(summary["config"])
    return "\n".join(lines)
