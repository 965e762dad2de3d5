"""The tables a study's report and `reproduce` show: experiment 2 per selector, the claims,
the decomposition, experiment 1 per arm and checkpoint, the headline of them all, and which stored
trial the report shows as its example. Values in, values out."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from delibctl.report.canvas import arm_label, selector_order

if TYPE_CHECKING:
    from delibctl.store.records import TrialRow

# The experiment-2 table and the claims table, as the report and `reproduce` show them.
NOT_RECORDED = "not recorded"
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


def experiment2_counts(summary: dict[str, Any]) -> dict[str, int | None]:
    """Each experiment-2 table's goal-bound trials (experiment2_caption): a study's, or each
    replicate's and the pooled ones."""
    parts = {p["study"]: goal_bound_count(p) for p in summary.get("replicates", ())}
    return {**parts, ("pooled" if parts else ""): goal_bound_count(summary)}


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
            gb_text = NOT_RECORDED
        elif gb is None:
            gb_text = "no goal-bound trials"
        else:
            gb_text = _interval(gb) + ("" if shared is not None else f" of {s['goal_bound_trials']}")
        share = s["out_of_reach_share_of_failures"]
        if s["failures"] == 0:
            share_text = "no failures"
        elif share is None:
            share_text = NOT_RECORDED
        else:
            share_text = f"{100 * share:.0f}% of {s['failures']}"
        rows.append((arm_label(name, part), _interval(s["interceptions_pct"]), gb_text,
                     _interval(s["reasoning_ms_per_100"], ",.0f"),
                     f"{s['goals_per_100']['mean']:.1f} ({s['goals_conceded']})", share_text))
    ceiling = part.get("ceiling")
    row = ("reachability ceiling (upper bound: trials not proven out of reach)",
           NOT_RECORDED if ceiling is None else _interval(ceiling["reachable_pct"]), "", "", "", "")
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


def claim_tally(claims: list[dict[str, Any]]) -> dict[str, int]:
    """How many claims hold, fail, and lack the evidence to say (too few runs, not significant
    either way, not rejected, not tested): the headline's three counts."""
    from delibctl.experiments.analysis import HOLDS

    holds = sum(c["verdict"] == HOLDS for c in claims)
    fails = sum(c["verdict"].startswith("fails") for c in claims)
    return {"hold": holds, "fail": fails, "lack evidence": len(claims) - holds - fails}


HEADLINE_COLUMNS = ("selector", "interceptions % (95% CI)", "reasoning ms / 100 trials (95% CI)")


def headline_rows(part: dict[str, Any]) -> list[tuple[str, ...]]:
    """The selectors and the paper's controls (each process at its largest budget) with their
    interceptions and reasoning time; the shallower fixed arms are left to the full table."""
    rows: list[tuple[str, ...]] = []
    for name in selector_order(part):
        s = part["experiment2"][name]
        if "@" in name or not s.get("runs", 1):
            continue
        rows.append((arm_label(name, part), _interval(s["interceptions_pct"]),
                     _interval(s["reasoning_ms_per_100"], ",.0f")))
    return rows


def experiment1_table(blocks: list[dict[str, Any]], group: bool) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """Experiment 1 as one row per arm (process, budget; a group: per study too) and one column
    per checkpoint: the RMS after that many training trials, with the arm's floor and samples."""
    done = sorted({b["trials_done"] for b in blocks})
    arms: dict[tuple[str, ...], dict[int, dict[str, Any]]] = {}
    for b in blocks:
        key = ((b["study"],) if group else ()) + (b["process"], f"{b['budget_ms']:g}")
        arms.setdefault(key, {})[b["trials_done"]] = b
    columns = (("study",) if group else ()) + ("process", "budget ms", "floor (m)", "samples",
                                               *(f"after {n}" for n in done))
    rows = []
    for key, at in arms.items():
        last = at[max(at)]
        rows.append((*key, f"{last['floor']:.4f}", str(last["samples"]),
                     *(f"{at[n]['rms']:.4f}" if n in at else "-" for n in done)))
    return columns, rows


# The example trial: the first intercepted one with this many cycles (a 3-cycle trial shows
# little of how the coordinator acts), else the longest intercepted, else the longest.
EXAMPLE_MIN_CYCLES = 8


def example_pick(rows: list[TrialRow], min_cycles: int = EXAMPLE_MIN_CYCLES) -> TrialRow | None:
    """The stored trial to show as the example (rows in (run, trial) order), or None if none."""
    intercepted = [r for r in rows if r.outcome == "intercepted"]
    for r in intercepted:
        if r.cycles >= min_cycles:
            return r
    pool = intercepted or rows
    return max(pool, key=lambda r: r.cycles) if pool else None  # max keeps the first of equals
