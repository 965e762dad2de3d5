"""A summary's tables as records (a list of dicts), numbers as numbers and each 95% interval as
three columns (``x``, ``x_low``, ``x_high``): what ``report`` prints, for a notebook
(``api.summary``, ``api.compare``). Pure: summaries in, records out."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

Records = list[dict[str, Any]]

# The measures of a selector's row, in the order the report's table shows them.
SELECTOR_COLUMNS = ("row", "selector", "runs", "trials", "interceptions_pct", "interceptions_pct_low",
                    "interceptions_pct_high", "goal_bound_interceptions_pct",
                    "goal_bound_interceptions_pct_low", "goal_bound_interceptions_pct_high",
                    "goal_bound_trials", "reasoning_ms_per_100",
                    "reasoning_ms_per_100_low", "reasoning_ms_per_100_high", "goals_conceded",
                    "goals_per_100", "goals_per_100_low", "goals_per_100_high", "failures",
                    "out_of_reach_share_of_failures", "gap_closed")


def interval(name: str, iv: dict[str, float] | None) -> dict[str, float | None]:
    """``{name: mean, name_low: low, name_high: high}`` (all None when there is no interval)."""
    iv = iv or {}
    return {name: iv.get("mean"), f"{name}_low": iv.get("low"), f"{name}_high": iv.get("high")}


def _row(**values: Any) -> dict[str, Any]:
    return {c: values.get(c) for c in SELECTOR_COLUMNS}


def selector_records(part: dict[str, Any]) -> Records:
    """The experiment-2 table of a summary (or of one replicate's part): a ``row`` "selector"
    per selector and fixed arm in the report's order, then the yardsticks the report puts
    beside them with their interceptions only: "ceiling" (the reachability ceiling, an upper
    bound), "sbs" and "vbs" (single and virtual best fixed arm in hindsight; ``gap_closed``:
    the coordinator's share of the gap between them)."""
    from delibctl.report.figures import selector_order

    out = []
    for name in selector_order(part):
        s = part["experiment2"][name]
        out.append(_row(row="selector", selector=name, runs=s["runs"], trials=s["trials"],
                        **interval("interceptions_pct", s["interceptions_pct"]),
                        **interval("goal_bound_interceptions_pct", s["goal_bound_interceptions_pct"]),
                        goal_bound_trials=s["goal_bound_trials"],
                        **interval("reasoning_ms_per_100", s["reasoning_ms_per_100"]),
                        goals_conceded=s["goals_conceded"], **interval("goals_per_100", s["goals_per_100"]),
                        failures=s["failures"],
                        out_of_reach_share_of_failures=s["out_of_reach_share_of_failures"]))
    ceiling = part.get("ceiling")
    if ceiling is not None:
        out.append(_row(row="ceiling", selector="reachability ceiling (upper bound)", runs=ceiling["runs"],
                        **interval("interceptions_pct", ceiling["reachable_pct"])))
    vb = part.get("virtual_best")
    if vb is not None:
        out.append(_row(row="sbs", selector=vb["sbs"], runs=vb["runs"],
                        **interval("interceptions_pct", vb["sbs_pct"])))
        out.append(_row(row="vbs", selector=f"virtual best of {len(vb['arms'])} fixed arms", runs=vb["runs"],
                        gap_closed=vb.get("coordinated_gap_closed"),
                        **interval("interceptions_pct", vb["vbs_pct"])))
    return out


def study_records(summary: dict[str, Any]) -> dict[str, Records]:
    """A study's or group's tables: ``selectors`` (a group's each replicate's, ``replicate``
    1..K, then the pooled, ``replicate`` None) and ``claims`` (as the report states them)."""
    parts = [(k, r) for k, r in enumerate(summary.get("replicates", ()), 1)] + [(None, summary)]
    selectors = [{"replicate": k, **row} for k, part in parts for row in selector_records(part)]
    return {"selectors": selectors, "claims": [dict(c) for c in summary["claims"]]}


def evaluate_records(summary: dict[str, Any]) -> dict[str, Records]:
    """An evaluate batch's tables: ``selectors`` (its selector and the ceiling) and ``runs``."""
    return {"selectors": selector_records(summary), "runs": [dict(r) for r in summary["per_run"]]}


def train_records(summary: dict[str, Any]) -> dict[str, Records]:
    """A train batch's tables: ``training`` (per process: trials, interceptions with the exact
    interval over trials, goals, reasoning time) and ``learning_curve``."""
    training = [{k: v for k, v in t.items() if k != "interceptions_pct"}
                | interval("interceptions_pct", t["interceptions_pct"]) for t in summary["training"]]
    return {"training": training, "learning_curve": [dict(c) for c in summary["learning_curve"]]}


PrintedTable = tuple[Any, ...]  # kinds.base.Table: title, columns, rows (and a caption)


def table_records(name: str, tables: Sequence[PrintedTable]) -> dict[str, Records]:
    """Printed tables as they are, a record per row keyed by the columns (cells are text): for a
    kind with no records of its own. The first table is called ``name``, any others by their
    titles (a seeds study's ``"across seeds"``)."""
    return {name if i == 0 else title: [dict(zip(columns, row, strict=True)) for row in rows]
            for i, (title, columns, rows, *_caption) in enumerate(tables)}
