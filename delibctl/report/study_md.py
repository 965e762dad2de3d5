"""report.md of a reproduce study or group: a headline box, then experiment 2, the claims
and experiment 1, each table followed by the figures it is drawn in, the figures beyond the
paper, and the settings that differ from the defaults."""

from __future__ import annotations

from typing import Any

from delibctl.report.figures import DECOMPOSITION_FIGURE, FIGURES, arm_label
from delibctl.report.markdown import config_md, figure_md, md_table, written_md
from delibctl.report.tables import (
    CLAIM_COLUMNS,
    DECOMPOSITION_COLUMNS,
    EXAMPLE_MIN_CYCLES,
    EXPERIMENT2_COLUMNS,
    HEADLINE_COLUMNS,
    claim_cells,
    claim_tally,
    decomposition_rows,
    experiment1_table,
    experiment2_caption,
    experiment2_counts,
    experiment2_rows,
    headline_rows,
)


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
    return lines + [""] + figure_md(*DECOMPOSITION_FIGURE)


def _intro(summary: dict[str, Any], group: bool) -> list[str]:
    """The title, what the study is (a group: its replicates) and any warning about it."""
    lines = [f"# delibctl study `{summary['study']}`", "",
             f"delibctl {summary['version']}. This project's numbers, read from its experience store, beside the "
             "paper's (Ulam, section V).", "", *written_md(summary)]
    if group:
        members = ", ".join(f"`{m['study']}` (seed {m['seed']})" for m in summary["group"]["members"])
        lines += [f"A group of {len(summary['group']['members'])} replicate studies, each trained and evaluated "
                  f"from its own seed derived from the group's: {members}. Each replicate's table comes first; "
                  "the pooled table and the claims use every paired run of every replicate.", ""]
        if summary["group"]["missing"]:
            lines += [f"Not run yet (finish with `delibctl reproduce --resume`): "
                      f"{', '.join(summary['group']['missing'])}.", ""]
    if summary.get("legacy"):
        lines += ["**Warning:** this study was recorded by an older delibctl, from before its science changed "
                  "(the exact-law knowledge, the cycle-end measure, no confirmation window, no reachability "
                  "ceiling); its config is shown with today's defaults for the settings it did not have.", ""]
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
             "time >= 0). \"not recorded\": the stored trials do not carry that fact: they were recorded by an "
             "older delibctl, which did not yet store whether a ball was goal-bound or out of reach, or by a "
             "trial loop that does not compute it.",
             ""]
    # What the tables' counts mean, said before them: each figure follows its table directly.
    lines += [experiment2_caption(experiment2_counts(summary)) + ".", ""]
    for k, part in enumerate(summary.get("replicates", ()), 1):
        lines += [f"### Replicate {k}: `{part['study']}` (seed {part['seed']})", ""]
        lines += md_table(EXPERIMENT2_COLUMNS, experiment2_rows(part)) + [""]
    if group:
        lines += ["### All replicates pooled", ""]
    lines += md_table(EXPERIMENT2_COLUMNS, experiment2_rows(summary)) + [""]
    for name in ("figure11_success.png", "figure12_reasoning_time.png", "tradeoff.png"):
        lines += figure_md(name, FIGURES[name])
    return lines


def _claims_section(summary: dict[str, Any], group: bool) -> list[str]:
    """The paper's claims as tested here (a group: also on each replicate alone), and the paper's numbers."""
    from delibctl.experiments.analysis import MIN_RUNS

    lines = ["## The paper's claims", "",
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
             "training trials (the columns \"after N\": RMS in metres after N trials), the profile snapshot "
             "Q(C, d, t) is scored against the "
             "errors of held-out validation trials of the same process (every budget scored, never learnt "
             "from): RMS of (Q - e) over those samples. The floor is the RMS of the same errors about "
             "their class means, which no per-class estimate can beat; errors are in metres (the paper's "
             "unit is not stated)." + (" A group's figure pools every replicate's validation samples." if group else ""),
             ""]
    columns, rows = experiment1_table(summary["experiment1"], group)
    lines += md_table(columns, rows) + [""]
    return lines + figure_md("figure10_rms.png", FIGURES["figure10_rms.png"])


def _differences_section(c: dict[str, Any]) -> list[str]:
    """Why these numbers differ from the paper's, in the terms of the config ``c``."""
    lines = ["", "## Why these numbers differ from the paper's", "",
             "- Some kicks cannot be reached at all (the reachability ceiling row), and the predictors' "
             "knowledge is approximate (each collision is predicted from the nearest stored element's outcome, "
             "as in the paper's Figure 7), so even the most accurate process misses what perfect prediction "
             "catches.",
             _measure_text(c["evaluation"]),
             f"- The impending-collision features look {c['perception']['lookahead']:g} s ahead and the coordinator "
             f"takes the cheapest arm within {c['learning']['tolerance']:g} m of the best. The defaults of both "
             f"were chosen on the tuning seeds {', '.join(map(str, c.get('tuning', {}).get('seeds', [])))} "
             "(docs/decisions.md has the table); a config or option that changes them says so itself.",
             "- The oracle is the virtual best on the evaluation measure (least error in hindsight, on the measure "
             "the coordinator optimises), not on interceptions. `perfect` is perfect prediction with our planner, "
             "not a ceiling either: the reachability ceiling is the only one.", ""]
    return lines


def _measure_text(e: dict[str, Any]) -> str:
    """How predictions are scored (``evaluation.measure``), as the differences list says it."""
    if e["measure"] == "horizon":
        return (f"- Predictions are scored on the mean error over the next {e['horizon_s']:g} s "
                "(`evaluation.measure = \"horizon\"`), the stretch the interception plan is made from, not only "
                "at the 200 ms cycle's end: at the cycle's end most arms predict the same straight leg, and "
                "profiles learnt on it cannot tell a good plan from a bad one.")
    if e["measure"] == "plan":
        return ("- Predictions are scored on what they made the goalie do (`evaluation.measure = \"plan\"`; "
                "the paper's section III allows it): the distance by which the ball passes the point the goalie "
                "heads for, not the distance from the predicted ball at the 200 ms cycle's end.")
    return ("- Predictions are scored at the 200 ms cycle's end (`evaluation.measure = \"cycle\"`), the "
            "paper's literal measure.")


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


def _headline(summary: dict[str, Any], group: bool) -> list[str]:
    """The box at the top: each selector's result and how the claims came out."""
    tally = claim_tally(summary["claims"])
    runs = max((s["runs"] for s in summary["experiment2"].values()), default=0)
    trials = max((s.get("trials", 0) for s in summary["experiment2"].values()), default=0)
    said = ", ".join(f"**{n}** {verb if n == 1 else plural}" for (verb, plural), n in
                     zip((("holds", "hold"), ("fails", "fail"), ("lacks evidence", "lack evidence")), tally.values()))
    lines = [(f"**At a glance**{' (all replicates pooled)' if group else ''}: {runs} run{'s' * (runs != 1)} "
              f"({trials:,} trials in all) per selector; means with 95% intervals over runs."), ""]
    lines += md_table(HEADLINE_COLUMNS, headline_rows(summary))
    vb = summary.get("virtual_best")
    if vb is not None:
        lines += ["", f"The single best fixed arm in hindsight: {arm_label(vb['sbs'], summary)}, "
                      f"{vb['sbs_pct']['mean']:.1f}% interceptions."]
    lines += ["", f"Of the {len(summary['claims'])} claims tested here: {said} "
                  "([the claims](#the-papers-claims))."]
    return ["> " + line if line else ">" for line in lines] + [""]


def study_markdown(summary: dict[str, Any]) -> str:
    """report.md of a study or group: the headline, then each section with its figures."""
    group = "replicates" in summary
    lines = _intro(summary, group) + _headline(summary, group)
    lines += _experiment2_section(summary, group)
    lines += _claims_section(summary, group)
    lines += _experiment1_section(summary, group)
    lines += ["## Beyond the paper: the coordinator's choices", "",
              "For each problem class the coordinator met in experiment 2, the share of the class's cycles on "
              "which each arm acted; the number of cycles is beside each row.", ""]
    lines += figure_md("choices_heatmap.png", FIGURES["choices_heatmap.png"])
    lines += ["## Beyond the paper: one coordinated trial", "",
              ("One experiment-2 trial of the coordinator replayed from its seed and the stored profiles: the first "
               f"it intercepted in at least {EXAMPLE_MIN_CYCLES} cycles (else its longest), named in the title as "
               "`delibctl runs show` takes it."), ""]
    lines += figure_md("example_trial.png", FIGURES["example_trial.png"])
    if summary.get("robustness"):
        lines += _robustness_section(summary["robustness"])
    if summary.get("decomposition"):
        lines += _decomposition_section(summary["decomposition"], group)
    lines += _differences_section(summary["config"])
    return "\n".join(lines + config_md(summary["config"]))
